// What llvmpipe on this machine can do for one 84 x 84 tile: time per view against triangle count,
// for MuJoCo's mjr_render path and for a minimal OpenGL path, so render/README.md can say where the
// floor is and how far each path is from it.
//
// Workload: a grid of 64 tiles (8 x 8, like the atlas at N = 32 x 2 cameras), each tile a view of
// G sphere meshes of T/G triangles each (UV spheres, together ~40 % of the tile) from its own
// camera (an orbit around the spheres, so no two tiles are alike). Per step every tile is drawn and
// the context finished (glFinish); the time per view is the step's time over 64.
//
// Paths (all in OSMesa's own buffer, one context per thread, LP_NUM_THREADS as the renderers set it):
//   mujoco     mjr_render per tile (MuJoCo 2.2's fixed-function path: display lists, per-geom
//              material and light state, per-viewport clear), the geoms a mesh asset of T/G
//              triangles; glFlush every 4 tiles (the atlas's default).
//   gl_tile    a core-profile context (OSMesaCreateContextAttribs, GL 4.5 core on Mesa 22.3): one
//              VBO + index buffer, one shader (per-vertex headlight + directional light, like the
//              fixed-function lighting), per tile glViewport + one uniform + one glDrawElements per
//              geom.
//   gl_inst    the same shader drawing every tile of the step in one glDrawElementsInstanced per
//              geom: instance i = tile i, its view-projection matrix an instanced attribute, the
//              tile placed in the atlas by the vertex shader and clipped to it by four
//              gl_ClipDistance planes.
// contexts:2 runs two threads, each its own context and half of the tiles (the two cores).
//
// At start it also prints how many triangles MuJoCo actually submits per view of the real scene
// (GL_PRIMITIVES_GENERATED around mjr_render, per camera, culled as the atlas culls), so the real
// views can be placed on the probe's curve.
//
//   bench_probe --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//               --benchmark_enable_random_interleaving=true        (one command line)
//   HANDS_SCENE=path.xml  the real scene to count (default envs/assets/button_press.xml)
#define GL_GLEXT_PROTOTYPES 1  // GL 4.5 entry points: libOSMesa exports them
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <functional>
#include <map>
#include <memory>
#include <semaphore>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <mujoco/mujoco.h>

#include "core/timer.hpp"
#include "render/context.hpp"
#include "render/cull.hpp"

namespace {

constexpr int kTile = 84;
constexpr int kCols = 8;
constexpr int kTiles = 64;
constexpr int kAtlas = kCols * kTile;  // 672, a multiple of 16 (llvmpipe's row pitch)
constexpr int kStepsPerRun = 8;
constexpr float kPi = 3.14159265358979f;

// A UV sphere of radius r at c with about `tris` triangles: positions and normals interleaved.
struct Mesh {
  std::vector<float> vn;           // (V, 6) position, normal
  std::vector<unsigned> idx;       // (3 T)
  int triangles() const { return int(idx.size() / 3); }
};
Mesh sphere(int tris, float r, const float c[3]) {
  // 2 * slices * (stacks - 1) triangles, slices = 2 * stacks.
  const int stacks = std::max(2, int(std::lround(std::sqrt(tris / 4.0))));
  const int slices = 2 * stacks;
  Mesh m;
  for (int i = 0; i <= stacks; ++i) {
    const float th = kPi * float(i) / float(stacks);
    for (int j = 0; j <= slices; ++j) {
      const float ph = 2 * kPi * float(j) / float(slices);
      const float n[3] = {std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)};
      for (int k = 0; k < 3; ++k) m.vn.push_back(c[k] + r * n[k]);
      for (int k = 0; k < 3; ++k) m.vn.push_back(n[k]);
    }
  }
  auto at = [&](int i, int j) { return unsigned(i * (slices + 1) + j); };
  for (int i = 0; i < stacks; ++i) {
    for (int j = 0; j < slices; ++j) {
      if (i > 0) m.idx.insert(m.idx.end(), {at(i, j), at(i + 1, j), at(i, j + 1)});
      if (i + 1 < stacks) m.idx.insert(m.idx.end(), {at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)});
    }
  }
  return m;
}

// The geoms of a probe scene: G spheres in a row-ish cluster about the origin.
std::vector<Mesh> probe_meshes(int tris, int geoms) {
  std::vector<Mesh> out;
  const int side = int(std::ceil(std::sqrt(double(geoms))));
  const float r = 0.5f / float(side);
  for (int g = 0; g < geoms; ++g) {
    const float c[3] = {(float(g % side) - 0.5f * float(side - 1)) * 2.2f * r,
                        (float(g / side) - 0.5f * float(side - 1)) * 2.2f * r, 0};
    out.push_back(sphere(std::max(8, tris / geoms), r, c));
  }
  return out;
}

// Camera of tile t: orbiting the origin at distance 3, fovy 45 (the spheres fill ~40 % of it).
struct Cam {
  float pos[3], fwd[3], up[3];
};
Cam tile_camera(int t) {
  const float az = 2 * kPi * float(t) / float(kTiles);
  const float el = 0.35f + 0.3f * float(t % 3);
  Cam c{};
  c.pos[0] = 3 * std::cos(el) * std::cos(az);
  c.pos[1] = 3 * std::cos(el) * std::sin(az);
  c.pos[2] = 3 * std::sin(el);
  for (int k = 0; k < 3; ++k) c.fwd[k] = -c.pos[k] / 3;
  // up = world z made orthogonal to fwd
  const float d = c.fwd[2];
  float u[3] = {-d * c.fwd[0], -d * c.fwd[1], 1 - d * c.fwd[2]};
  const float n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  for (int k = 0; k < 3; ++k) c.up[k] = u[k] / n;
  return c;
}
constexpr float kFovy = 45, kNear = 0.1f, kFar = 10;

// Column-major projection * view for a camera (OpenGL conventions, as mjr_render sets them).
std::array<float, 16> view_projection(const Cam& c) {
  const float* f = c.fwd;
  const float* u = c.up;
  const float s[3] = {f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]};
  float v[16] = {};  // view, column-major
  for (int k = 0; k < 3; ++k) {
    v[4 * k + 0] = s[k];
    v[4 * k + 1] = u[k];
    v[4 * k + 2] = -f[k];
  }
  v[12] = -(s[0] * c.pos[0] + s[1] * c.pos[1] + s[2] * c.pos[2]);
  v[13] = -(u[0] * c.pos[0] + u[1] * c.pos[1] + u[2] * c.pos[2]);
  v[14] = f[0] * c.pos[0] + f[1] * c.pos[1] + f[2] * c.pos[2];
  v[15] = 1;
  const float t = 1 / std::tan(kFovy * kPi / 360);
  float p[16] = {};
  p[0] = t;
  p[5] = t;
  p[10] = -(kFar + kNear) / (kFar - kNear);
  p[11] = -1;
  p[14] = -2 * kFar * kNear / (kFar - kNear);
  std::array<float, 16> out{};
  for (int col = 0; col < 4; ++col) {
    for (int row = 0; row < 4; ++row) {
      float acc = 0;
      for (int k = 0; k < 4; ++k) acc += p[4 * k + row] * v[4 * col + k];
      out[4 * col + row] = acc;
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// The mujoco path: an MJCF with the probe's meshes, a light and a headlight like the real scene.

std::string probe_xml(const std::vector<Mesh>& meshes) {
  std::ostringstream x;
  x << "<mujoco><visual><quality shadowsize=\"0\" offsamples=\"0\"/>"
       "<headlight ambient=\"0.35 0.35 0.35\" diffuse=\"0.55 0.55 0.55\" specular=\"0.05 0.05 0.05\"/>"
       "<global offwidth=\"84\" offheight=\"84\" fovy=\"45\"/><map znear=\"0.02\" zfar=\"2\"/></visual>"
       "<statistic extent=\"5\" center=\"0 0 0\"/><asset>";
  for (size_t g = 0; g < meshes.size(); ++g) {
    x << "<mesh name=\"m" << g << "\" vertex=\"";
    for (size_t i = 0; i < meshes[g].vn.size(); i += 6) {
      x << meshes[g].vn[i] << ' ' << meshes[g].vn[i + 1] << ' ' << meshes[g].vn[i + 2] << ' ';
    }
    x << "\" face=\"";
    for (unsigned i : meshes[g].idx) x << i << ' ';
    x << "\"/>";
  }
  x << "</asset><worldbody><light directional=\"true\" pos=\"0 0 3\" dir=\"0 0 -1\" diffuse=\"0.5 0.5 0.5\"/>";
  for (size_t g = 0; g < meshes.size(); ++g) {
    x << "<geom type=\"mesh\" mesh=\"m" << g << "\" rgba=\"0.8 0.3 0.2 1\" contype=\"0\" conaffinity=\"0\"/>";
  }
  x << "</worldbody></mujoco>";
  return x.str();
}

// The probe scenes are generated text: MuJoCo's virtual file system loads them without a
// temporary file.
hands::render::ModelPtr load_xml_string(const std::string& xml) {
  const char* name = "probe.xml";
  auto vfs = std::make_unique<mjVFS>();  // ~2 MB of name slots: not on the stack
  mj_defaultVFS(vfs.get());
  if (mj_makeEmptyFileVFS(vfs.get(), name, static_cast<int>(xml.size())) != 0) {
    throw std::runtime_error("probe scene: mj_makeEmptyFileVFS failed");
  }
  std::memcpy(vfs->filedata[mj_findFileVFS(vfs.get(), name)], xml.data(), xml.size());
  char err[1000] = "";
  hands::render::ModelPtr m(mj_loadXML(name, vfs.get(), err, sizeof(err)));
  mj_deleteVFS(vfs.get());
  if (!m) throw std::runtime_error(std::string("probe scene: ") + err);
  return m;
}

// One drawing thread with its own context; `job` is called on it per step.
class GlThread {
 public:
  GlThread(std::function<void()> setup, std::function<void()> step, std::function<void()> teardown) {
    thread_ = std::thread([=, this] {
      try {
        setup();
      } catch (const std::exception& e) {
        error_ = e.what();
      }
      ready_.release();
      while (true) {
        go_.acquire();
        if (stop_) break;
        if (error_.empty()) step();
        done_.release();
      }
      if (error_.empty()) teardown();
    });
    ready_.acquire();
    if (!error_.empty()) {
      stop_ = true;
      go_.release();
      thread_.join();
      throw std::runtime_error(error_);
    }
  }
  ~GlThread() {
    stop_ = true;
    go_.release();
    thread_.join();
  }
  void start() { go_.release(); }
  void wait() { done_.acquire(); }

 private:
  std::thread thread_;
  std::binary_semaphore ready_{0}, go_{0}, done_{0};
  bool stop_ = false;
  std::string error_;
};

OSMesaContext make_context(bool core, std::vector<uint8_t>& buf) {
  OSMesaContext ctx = nullptr;
  if (core) {
    const int attribs[] = {OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 24, OSMESA_PROFILE, OSMESA_CORE_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION, 4, OSMESA_CONTEXT_MINOR_VERSION, 5, 0};
    ctx = OSMesaCreateContextAttribs(attribs, nullptr);
    if (!ctx) throw std::runtime_error("OSMesaCreateContextAttribs: no GL 4.5 core-profile context");
  } else {
    ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
    if (!ctx) throw std::runtime_error("OSMesaCreateContextExt failed");
  }
  buf.assign(size_t(kAtlas) * kAtlas * 4, 0);
  if (!OSMesaMakeCurrent(ctx, buf.data(), GL_UNSIGNED_BYTE, kAtlas, kAtlas)) {
    throw std::runtime_error("OSMesaMakeCurrent failed");
  }
  return ctx;
}

// State of one context of the mujoco path.
struct MjState {
  std::vector<uint8_t> buf;
  OSMesaContext ctx = nullptr;
  mjrContext con;
  mjvScene scene;
  mjvOption opt;
  mjvCamera cam;
  mjvPerturb pert;
  mjData* data = nullptr;
};

void mj_setup(MjState& s, const mjModel* m) {
  s.ctx = make_context(false, s.buf);
  mjr_defaultContext(&s.con);
  mjr_makeContext(m, &s.con, mjFONTSCALE_50);
  mjr_setBuffer(mjFB_WINDOW, &s.con);
  mjv_defaultScene(&s.scene);
  mjv_makeScene(m, &s.scene, 1000);
  hands::render::apply_scene_flags(&s.scene);
  mjv_defaultOption(&s.opt);
  mjv_defaultPerturb(&s.pert);
  mjv_defaultCamera(&s.cam);
  s.data = mj_makeData(m);
  mj_forward(m, s.data);
  mjv_updateScene(m, s.data, &s.opt, &s.pert, &s.cam, mjCAT_ALL, &s.scene);
}

// mjr_render of tiles [first, end): the scene's camera set to each tile's orbit camera.
void mj_step_tiles(MjState& s, int first, int end) {
  for (int t = first; t < end; ++t) {
    const Cam c = tile_camera(t);
    for (auto& gc : s.scene.camera) {
      for (int k = 0; k < 3; ++k) {
        gc.pos[k] = c.pos[k];
        gc.forward[k] = c.fwd[k];
        gc.up[k] = c.up[k];
      }
      gc.frustum_near = kNear;
      gc.frustum_far = kFar;
      gc.frustum_top = kNear * std::tan(kFovy * kPi / 360);
      gc.frustum_bottom = -gc.frustum_top;
      gc.frustum_center = 0;
    }
    const mjrRect vp{(t % kCols) * kTile, (t / kCols) * kTile, kTile, kTile};
    mjr_render(vp, &s.scene, &s.con);
    if ((t - first + 1) % 4 == 0) glFlush();
  }
  glFinish();
}

void mj_teardown(MjState& s) {
  mj_deleteData(s.data);
  mjv_freeScene(&s.scene);
  mjr_freeContext(&s.con);
  OSMesaDestroyContext(s.ctx);
}

// ---------------------------------------------------------------------------------------------
// The minimal core-profile path.

const char* kVs = R"(#version 450 core
layout(location = 0) in vec3 pos;
layout(location = 1) in vec3 nrm;
layout(location = 2) in mat4 inst_vp;   // per instance (gl_inst) or constant attribute (gl_tile)
layout(location = 6) in vec4 inst_tile; // NDC scale (xy) and offset (zw) of the tile in the atlas
layout(location = 10) in vec3 inst_eye; // headlight direction (towards the camera)
uniform vec3 rgb;
uniform int tiled;
out vec3 col;
out float gl_ClipDistance[4];
void main() {
  vec4 c = inst_vp * vec4(pos, 1.0);
  gl_ClipDistance[0] = c.w - c.x;
  gl_ClipDistance[1] = c.w + c.x;
  gl_ClipDistance[2] = c.w - c.y;
  gl_ClipDistance[3] = c.w + c.y;
  if (tiled != 0) c.xy = c.xy * inst_tile.xy + inst_tile.zw * c.w;
  gl_Position = c;
  vec3 n = normalize(nrm);
  float head = max(dot(n, inst_eye), 0.0);
  float top = max(n.z, 0.0);
  col = rgb * (0.35 + 0.55 * head + 0.5 * top) + 0.05 * pow(head, 10.0);
})";
const char* kFs = R"(#version 450 core
in vec3 col;
out vec4 frag;
void main() { frag = vec4(min(col, vec3(1.0)), 1.0); })";

GLuint compile(GLenum type, const char* src) {
  const GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2000];
    glGetShaderInfoLog(s, sizeof(log), nullptr, log);
    throw std::runtime_error(std::string("shader: ") + log);
  }
  return s;
}

struct GlState {
  std::vector<uint8_t> buf;
  OSMesaContext ctx = nullptr;
  GLuint prog = 0, vao = 0, vbo = 0, ibo = 0, inst = 0;
  std::vector<GLint> first_index;  // (G) offset of each geom's indices
  std::vector<GLsizei> count;      // (G)
  std::vector<GLint> base_vertex;  // (G)
  GLint u_rgb = -1, u_tiled = -1;
  std::vector<float> inst_data;    // (64, 16 + 4 + 3)
};
constexpr int kInstFloats = 23;

void gl_setup(GlState& s, const std::vector<Mesh>& meshes) {
  s.ctx = make_context(true, s.buf);
  s.prog = glCreateProgram();
  glAttachShader(s.prog, compile(GL_VERTEX_SHADER, kVs));
  glAttachShader(s.prog, compile(GL_FRAGMENT_SHADER, kFs));
  glLinkProgram(s.prog);
  GLint ok = 0;
  glGetProgramiv(s.prog, GL_LINK_STATUS, &ok);
  if (!ok) throw std::runtime_error("program link failed");
  s.u_rgb = glGetUniformLocation(s.prog, "rgb");
  s.u_tiled = glGetUniformLocation(s.prog, "tiled");
  std::vector<float> vn;
  std::vector<unsigned> idx;
  for (const Mesh& m : meshes) {
    s.first_index.push_back(GLint(idx.size()));
    s.count.push_back(GLsizei(m.idx.size()));
    s.base_vertex.push_back(GLint(vn.size() / 6));
    vn.insert(vn.end(), m.vn.begin(), m.vn.end());
    idx.insert(idx.end(), m.idx.begin(), m.idx.end());
  }
  glGenVertexArrays(1, &s.vao);
  glBindVertexArray(s.vao);
  glGenBuffers(1, &s.vbo);
  glBindBuffer(GL_ARRAY_BUFFER, s.vbo);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(vn.size() * 4), vn.data(), GL_STATIC_DRAW);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 24, nullptr);
  glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 24, reinterpret_cast<void*>(12));
  glEnableVertexAttribArray(0);
  glEnableVertexAttribArray(1);
  glGenBuffers(1, &s.ibo);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, s.ibo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, GLsizeiptr(idx.size() * 4), idx.data(), GL_STATIC_DRAW);
  // Per-tile data: view-projection, tile placement, headlight direction.
  s.inst_data.resize(size_t(kTiles) * kInstFloats);
  for (int t = 0; t < kTiles; ++t) {
    float* d = s.inst_data.data() + size_t(t) * kInstFloats;
    const Cam c = tile_camera(t);
    const auto vp = view_projection(c);
    std::copy(vp.begin(), vp.end(), d);
    const float sc = float(kTile) / float(kAtlas);
    d[16] = sc;
    d[17] = sc;
    d[18] = -1 + sc * (2 * float(t % kCols) + 1);
    d[19] = -1 + sc * (2 * float(t / kCols) + 1);
    for (int k = 0; k < 3; ++k) d[20 + k] = -c.fwd[k];
  }
  glGenBuffers(1, &s.inst);
  glBindBuffer(GL_ARRAY_BUFFER, s.inst);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(s.inst_data.size() * 4), s.inst_data.data(), GL_STATIC_DRAW);
  for (int k = 0; k < 4; ++k) {
    glVertexAttribPointer(2 + k, 4, GL_FLOAT, GL_FALSE, kInstFloats * 4, reinterpret_cast<void*>(size_t(16 * k)));
    glVertexAttribDivisor(2 + k, 1);
  }
  glVertexAttribPointer(6, 4, GL_FLOAT, GL_FALSE, kInstFloats * 4, reinterpret_cast<void*>(size_t(64)));
  glVertexAttribDivisor(6, 1);
  glVertexAttribPointer(10, 3, GL_FLOAT, GL_FALSE, kInstFloats * 4, reinterpret_cast<void*>(size_t(80)));
  glVertexAttribDivisor(10, 1);
  glUseProgram(s.prog);
  glUniform3f(s.u_rgb, 0.8f, 0.3f, 0.2f);
  for (int k = 0; k < 4; ++k) glEnable(GL_CLIP_DISTANCE0 + k);
  glEnable(GL_DEPTH_TEST);
  glEnable(GL_CULL_FACE);
  glClearColor(0.1f, 0.1f, 0.1f, 1);
}

void set_tile_attribs(const GlState& s, int t, bool instanced) {
  if (instanced) {
    for (int k : {2, 3, 4, 5, 6, 10}) glEnableVertexAttribArray(GLuint(k));
    return;
  }
  for (int k : {2, 3, 4, 5, 6, 10}) glDisableVertexAttribArray(GLuint(k));
  const float* d = s.inst_data.data() + size_t(t) * kInstFloats;
  for (int k = 0; k < 4; ++k) glVertexAttrib4fv(GLuint(2 + k), d + 4 * k);
  glVertexAttrib3fv(10, d + 20);
}

// Draws tiles [first, end): one draw per geom per tile, or one instanced draw per geom for all.
void gl_step_tiles(GlState& s, int first, int end, bool instanced) {
  glViewport(0, 0, kAtlas, kAtlas);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  if (instanced) {
    set_tile_attribs(s, 0, true);
    glUniform1i(s.u_tiled, 1);
    for (size_t g = 0; g < s.count.size(); ++g) {
      glDrawElementsInstancedBaseVertexBaseInstance(
          GL_TRIANGLES, s.count[g], GL_UNSIGNED_INT, reinterpret_cast<void*>(size_t(s.first_index[g]) * 4),
          end - first, s.base_vertex[g], GLuint(first));
    }
  } else {
    glUniform1i(s.u_tiled, 0);
    for (int t = first; t < end; ++t) {
      glViewport((t % kCols) * kTile, (t / kCols) * kTile, kTile, kTile);
      set_tile_attribs(s, t, false);
      for (size_t g = 0; g < s.count.size(); ++g) {
        glDrawElementsBaseVertex(GL_TRIANGLES, s.count[g], GL_UNSIGNED_INT,
                                 reinterpret_cast<void*>(size_t(s.first_index[g]) * 4), s.base_vertex[g]);
      }
      if ((t - first + 1) % 4 == 0) glFlush();
    }
  }
  glFinish();
}

void gl_teardown(GlState& s) {
  glDeleteBuffers(1, &s.vbo);
  glDeleteBuffers(1, &s.ibo);
  glDeleteBuffers(1, &s.inst);
  glDeleteVertexArrays(1, &s.vao);
  glDeleteProgram(s.prog);
  OSMesaDestroyContext(s.ctx);
}

// ---------------------------------------------------------------------------------------------

enum class Path { kMujoco, kGlTile, kGlInst };
const char* path_name(Path p) {
  return p == Path::kMujoco ? "mujoco" : p == Path::kGlTile ? "gl_tile" : "gl_inst";
}

std::map<std::string, std::vector<double>>& us_per_view() {
  static std::map<std::string, std::vector<double>> r;
  return r;
}
std::map<std::string, std::vector<double>>& cpu_us_per_view() {
  static std::map<std::string, std::vector<double>> r;
  return r;
}
double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void run_probe(benchmark::State& state, Path path, int tris, int geoms, int contexts, const std::string& name) {
  const std::vector<Mesh> meshes = tris > 0 ? probe_meshes(tris, geoms) : std::vector<Mesh>{};
  int real_tris = 0;
  for (const Mesh& m : meshes) real_tris += m.triangles();
  hands::render::ModelPtr model;
  if (path == Path::kMujoco) model = load_xml_string(probe_xml(meshes));
  std::vector<std::unique_ptr<MjState>> mj(contexts);
  std::vector<std::unique_ptr<GlState>> gl(contexts);
  std::vector<std::unique_ptr<GlThread>> threads;
  try {
    for (int k = 0; k < contexts; ++k) {
      const int first = kTiles * k / contexts, end = kTiles * (k + 1) / contexts;
      if (path == Path::kMujoco) {
        mj[k] = std::make_unique<MjState>();
        MjState* s = mj[k].get();
        const mjModel* m = model.get();
        threads.push_back(std::make_unique<GlThread>([s, m] { mj_setup(*s, m); },
                                                     [s, first, end] { mj_step_tiles(*s, first, end); },
                                                     [s] { mj_teardown(*s); }));
      } else {
        gl[k] = std::make_unique<GlState>();
        GlState* s = gl[k].get();
        const bool inst = path == Path::kGlInst;
        threads.push_back(std::make_unique<GlThread>([s, &meshes] { gl_setup(*s, meshes); },
                                                     [s, first, end, inst] { gl_step_tiles(*s, first, end, inst); },
                                                     [s] { gl_teardown(*s); }));
      }
    }
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  auto step = [&] {
    for (auto& t : threads) t->start();
    for (auto& t : threads) t->wait();
  };
  step();  // warm-up: llvmpipe compiles its shaders on first use
  step();
  double seconds = 0;
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) {
    hands::Stopwatch sw;
    step();
    const double s = sw.seconds();
    seconds += s;
    state.SetIterationTime(s);
  }
  const double views = double(kTiles) * double(state.iterations());
  const double us = 1e6 * seconds / views;
  us_per_view()[name].push_back(us);
  // CPU time of every thread per view: what a view costs the machine whatever the load (on a
  // shared machine the wall time also holds the time other processes had the cores).
  const double cpu_us = 1e6 * (process_cpu_seconds() - cpu0) / views;
  cpu_us_per_view()[name].push_back(cpu_us);
  state.counters["us_per_view"] = us;
  state.counters["cpu_us_per_view"] = cpu_us;
  state.counters["views_per_s"] = views / seconds;
  state.counters["tris_per_view"] = real_tris;
  threads.clear();
}

// Triangles mjr_render submits per view of the real scene (GL_PRIMITIVES_GENERATED), per camera,
// with the atlas's culling: what the probe's curve is read at.
void count_real_scene() {
  std::string path = HANDS_SOURCE_DIR "/envs/assets/button_press.xml";
  if (const char* p = std::getenv("HANDS_SCENE")) path = p;
  char err[1000] = "";
  hands::render::ModelPtr src(mj_loadXML(path.c_str(), nullptr, err, sizeof(err)));
  if (!src) {
    std::fprintf(stderr, "probe: cannot load %s: %s\n", path.c_str(), err);
    return;
  }
  auto model = hands::render::copy_render_model(src.get(), kTile, kTile);
  MjState s;
  mj_setup(s, model.get());
  std::vector<mjvGeom> scratch(1000);
  std::fprintf(stderr, "primitives per view of %s (culled; GL_PRIMITIVES_GENERATED: a quad counts once, llvmpipe draws it as 2 triangles):\n", path.c_str());
  GLuint q = 0;
  glGenQueries(1, &q);
  for (int cam = 0; cam < model->ncam; ++cam) {
    mjvCamera mc;
    mjv_defaultCamera(&mc);
    mc.type = mjCAMERA_FIXED;
    mc.fixedcamid = cam;
    mjv_updateScene(model.get(), s.data, &s.opt, &s.pert, &mc, mjCAT_ALL, &s.scene);
    glBeginQuery(GL_PRIMITIVES_GENERATED, q);
    hands::render::render_culled({0, 0, kTile, kTile}, &s.scene, &s.con, model.get(), scratch.data());
    glEndQuery(GL_PRIMITIVES_GENERATED);
    GLuint prims = 0;
    glGetQueryObjectuiv(q, GL_QUERY_RESULT, &prims);
    const int kept = hands::render::visible_geoms(scratch.data(), &s.scene, model.get(), 1.0f);
    std::fprintf(stderr, "  camera %-4s %6u primitives, %d of %d geoms drawn\n", mj_id2name(model.get(), mjOBJ_CAMERA, cam),
                 prims, kept, s.scene.ngeom);
    // Where they come from: each drawn geom alone, its type and triangles (HANDS_PROBE_GEOMS=1).
    if (std::getenv("HANDS_PROBE_GEOMS")) {
      mjvGeom* own = s.scene.geoms;
      const int nown = s.scene.ngeom;
      for (int i = 0; i < kept; ++i) {
        mjvGeom one = scratch[size_t(i)];
        s.scene.geoms = &one;
        s.scene.ngeom = 1;
        glBeginQuery(GL_PRIMITIVES_GENERATED, q);
        mjr_render({0, 0, kTile, kTile}, &s.scene, &s.con);
        glEndQuery(GL_PRIMITIVES_GENERATED);
        GLuint p1 = 0;
        glGetQueryObjectuiv(q, GL_QUERY_RESULT, &p1);
        const char* gname = one.objtype == mjOBJ_GEOM ? mj_id2name(model.get(), mjOBJ_GEOM, one.objid) : nullptr;
        std::fprintf(stderr, "      type %d %-16s %5u\n", one.type, gname ? gname : "-", p1);
      }
      s.scene.geoms = own;
      s.scene.ngeom = nown;
    }
  }
  glDeleteQueries(1, &q);
  mj_teardown(s);
}

void print_summary() {
  std::fprintf(stderr, "\nmedian us per 84x84 view (64 tiles per step):\n");
  for (const auto& [name, v] : us_per_view()) {
    std::fprintf(stderr, "  %-40s %9.1f us/view  %8.0f views/s  %9.1f CPU us/view  (%zu runs)\n", name.c_str(),
                 median(v), 1e6 / median(v), median(cpu_us_per_view()[name]), v.size());
  }
}

void register_all() {
  struct C { int tris, geoms; };
  const std::vector<C> sizes = {{0, 1}, {128, 1}, {512, 1}, {2048, 1}, {8192, 1}, {32768, 1}, {2048, 16}, {2048, 64}};
  for (Path p : {Path::kMujoco, Path::kGlTile, Path::kGlInst}) {
    for (C c : sizes) {
      for (int contexts : {1, 2}) {
        if (contexts == 2 && !(c.geoms == 1 && (c.tris == 512 || c.tris == 2048))) continue;
        if (c.tris == 0 && c.geoms > 1) continue;
        const std::string name = std::string("probe/") + path_name(p) + "/tris:" + std::to_string(c.tris) +
                                 "/geoms:" + std::to_string(c.geoms) + "/contexts:" + std::to_string(contexts);
        benchmark::RegisterBenchmark(name.c_str(), [=](benchmark::State& s) { run_probe(s, p, c.tris, c.geoms, contexts, name); })
            ->UseManualTime()
            ->Iterations(kStepsPerRun)
            ->Unit(benchmark::kMillisecond);
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  hands::render::set_llvmpipe_threads(hands::render::llvmpipe_threads());
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  count_real_scene();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  print_summary();
  return 0;
}
