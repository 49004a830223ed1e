#include "render/atlas.hpp"

#include <GL/osmesa.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <semaphore>
#include <thread>

#include "core/error.hpp"
#include "core/files.hpp"
#include "render/cull.hpp"

namespace hands::render {
namespace {

// llvmpipe's largest framebuffer side (and GL_MAX_RENDERBUFFER_SIZE for the FBO).
constexpr int kMaxSide = 16384;
constexpr int kMaxSceneGeoms = 2000;

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

struct Atlas::Sync {
  std::counting_semaphore<> done{0};
};

// One render context on its own thread (an OpenGL context is current per thread), drawing the
// tiles [first, end). Every context draws into a buffer of the whole atlas, each tile at its own
// place, so a tile's pixels do not depend on how many contexts share the work.
struct Atlas::Worker {
  int first = 0;
  int end = 0;
  std::thread thread;
  std::binary_semaphore start{0};
  std::unique_ptr<GlContext> gl;
  mjvScene scene;
  mjvOption option;
  mjvPerturb perturb;
  std::vector<mjvCamera> cams;  // (C)
  std::vector<mjvGeom> visible;  // (kMaxSceneGeoms) culling scratch
  // Static layer: tiles of this share whose camera uses it, and their cached layer.
  const uint32_t* depth = nullptr;  // OSMesa depth buffer (atlas_h, buf_w), bottom row first
  std::vector<int> layer_of;        // (end - first) index into the layer or -1
  std::vector<uint8_t> layer_rgba;  // (L, H, W, 4) bottom row first
  std::vector<uint32_t> layer_depth;  // (L, H, W) bottom row first
  bool layer_ready = false;
  std::vector<uint8_t> rgb;     // kOffscreen read-back band: (band_h, atlas_w, 3), bottom row first
  int band_y = 0;               // GL row of the band's first row
  int band_h = 0;
  double t_scene = 0, t_render = 0, t_finish = 0;
  std::exception_ptr error;
};

Atlas::Atlas(const mjModel* model, int num_envs, std::vector<int> cameras, AtlasConfig cfg)
    : cfg_(cfg), num_envs_(num_envs), cameras_(std::move(cameras)), sync_(std::make_unique<Sync>()) {
  const int c = int(cameras_.size());
  if (num_envs < 1) throw Error("render: atlas needs at least one env, got " + std::to_string(num_envs));
  if (c < 1) throw Error("render: atlas needs at least one camera");
  for (int cam : cameras_) {
    if (cam < 0 || cam >= model->ncam) {
      throw Error("render: camera id " + std::to_string(cam) + " out of range [0, " +
                  std::to_string(model->ncam) + ")");
    }
  }
  if (cfg_.width < 1 || cfg_.height < 1 || cfg_.width > kMaxSide || cfg_.height > kMaxSide) {
    throw Error("render: bad tile size " + std::to_string(cfg_.width) + " x " + std::to_string(cfg_.height));
  }
  tiles_ = num_envs * c;
  if (cfg_.contexts < 1) throw Error("render: contexts must be >= 1, got " + std::to_string(cfg_.contexts));
  cfg_.contexts = std::min(cfg_.contexts, tiles_);  // a context with no tile would only idle

  // Grid: as square as fits, then as many columns as the side limit allows.
  const int max_cols = kMaxSide / cfg_.width;
  cols_ = std::min(int(std::ceil(std::sqrt(double(tiles_)))), max_cols);
  rows_ = (tiles_ + cols_ - 1) / cols_;
  if (rows_ * cfg_.height > kMaxSide) {
    throw Error("render: " + std::to_string(tiles_) + " tiles of " + std::to_string(cfg_.width) + " x " +
                std::to_string(cfg_.height) + " do not fit one " + std::to_string(kMaxSide) +
                "-pixel framebuffer");
  }
  const int atlas_w = cols_ * cfg_.width;
  const int atlas_h = rows_ * cfg_.height;
  buf_w_ = (atlas_w + 15) / 16 * 16;  // rows of 64-byte multiples: llvmpipe's own row pitch
  // The offscreen FBO is only used with kOffscreen; keep it one tile otherwise.
  model_ = cfg_.target == Target::kOffscreen ? copy_render_model(model, atlas_w, atlas_h)
                                             : copy_render_model(model, cfg_.width, cfg_.height);
  obs_.assign(size_t(tiles_) * 3 * cfg_.height * cfg_.width, 0);
  if (cfg_.lod.enabled && cfg_.lod.flat_planes && planes_may_be_flat(model_.get())) flatten_planes(model_.get());
  // Levels draw into the one buffer bound, which is the window's; an offscreen level would bind
  // its own FBO, so kOffscreen keeps one level.
  LodConfig tess = cfg_.lod;
  tess.tessellation = tess.tessellation && cfg_.target == Target::kWindow;
  lod_ = LodModels(model_.get(), cfg_.width, cfg_.height, tess, cameras_);
  for (int cam : cameras_) {
    cam_level_.push_back(lod_.level_of[size_t(cam)]);
    cam_quality_.push_back(model_quality(lod_.models[size_t(cam_level_.back())]));
  }

  // Static bodies: no joint and no mocap body from them up to the world.
  static_body_.assign(model_->nbody, 1);
  for (int b = 1; b < model_->nbody; ++b) {
    for (int x = b; x > 0; x = model_->body_parentid[x]) {
      if (model_->body_jntnum[x] > 0 || model_->body_mocapid[x] >= 0) {
        static_body_[b] = 0;
        break;
      }
    }
  }
  bool layer_ok = cfg_.static_layer && cfg_.target == Target::kWindow;
  for (int i = 0; i < model_->nlight; ++i) {
    layer_ok = layer_ok && model_->light_mode[i] == mjCAMLIGHT_FIXED && static_body_[model_->light_bodyid[i]];
  }
  for (int g = 0; g < model_->ngeom; ++g) {
    const int mat = model_->geom_matid[g];
    layer_ok = layer_ok && model_->geom_rgba[4 * g + 3] >= 1.0f && (mat < 0 || model_->mat_rgba[4 * mat + 3] >= 1.0f);
  }
  for (int cam : cameras_) {
    cam_static_.push_back(layer_ok && model_->cam_mode[cam] == mjCAMLIGHT_FIXED &&
                          static_body_[model_->cam_bodyid[cam]]);
    use_static_ = use_static_ || cam_static_.back();
  }

  // Start the workers one at a time; each makes its context on its own thread.
  std::binary_semaphore ready{0};
  for (int k = 0; k < cfg_.contexts; ++k) {
    auto w = std::make_unique<Worker>();
    w->first = int(int64_t(tiles_) * k / cfg_.contexts);
    w->end = int(int64_t(tiles_) * (k + 1) / cfg_.contexts);
    const int row_first = w->first / cols_;
    const int row_last = (w->end - 1) / cols_;
    w->band_y = (rows_ - 1 - row_last) * cfg_.height;
    w->band_h = (row_last - row_first + 1) * cfg_.height;
    Worker* wp = w.get();
    workers_.push_back(std::move(w));
    wp->thread = std::thread([this, wp, &ready] {
      try {
        wp->gl = std::make_unique<GlContext>(model_.get(), buf_w_, rows_ * cfg_.height, cfg_.target,
                                             lod_.levels());
        if (use_static_) {
          GLint dw = 0, dh = 0, bytes = 0;
          void* dbuf = nullptr;
          if (!OSMesaGetDepthBuffer(OSMesaGetCurrentContext(), &dw, &dh, &bytes, &dbuf) || bytes != 4 ||
              dw != buf_w_ || dh != rows_ * cfg_.height) {
            throw Error("render: no 32-bit OSMesa depth buffer for the static layer");
          }
          wp->depth = static_cast<const uint32_t*>(dbuf);
          int layers = 0;
          for (int t = wp->first; t < wp->end; ++t) {
            wp->layer_of.push_back(cam_static_[t % int(cameras_.size())] ? layers++ : -1);
          }
          const size_t px = size_t(layers) * cfg_.width * cfg_.height;
          wp->layer_rgba.assign(px * 4, 0);
          wp->layer_depth.assign(px, 0);
        }
        mjv_defaultScene(&wp->scene);
        mjv_makeScene(model_.get(), &wp->scene, kMaxSceneGeoms);
        apply_scene_flags(&wp->scene);
        mjv_defaultOption(&wp->option);
        mjv_defaultPerturb(&wp->perturb);
        for (int cam : cameras_) {
          mjvCamera mc;
          mjv_defaultCamera(&mc);
          mc.type = mjCAMERA_FIXED;
          mc.fixedcamid = cam;
          wp->cams.push_back(mc);
        }
        wp->visible.resize(kMaxSceneGeoms);
        if (cfg_.target == Target::kOffscreen) wp->rgb.assign(size_t(wp->band_h) * cols_ * cfg_.width * 3, 0);
      } catch (...) {
        wp->error = std::current_exception();
      }
      ready.release();
      if (!wp->error) run_worker(*wp);
    });
    ready.acquire();
    if (wp->error) {
      std::exception_ptr e = wp->error;
      stop_ = true;
      for (auto& o : workers_) {
        o->start.release();
        o->thread.join();
      }
      std::rethrow_exception(e);
    }
  }
}

Atlas::~Atlas() {
  stop_ = true;
  for (auto& w : workers_) w->start.release();
  for (auto& w : workers_) w->thread.join();
}

void Atlas::run_worker(Worker& w) {
  while (true) {
    w.start.acquire();
    if (stop_) break;
    try {
      draw_share(w);
    } catch (...) {
      w.error = std::current_exception();
    }
    sync_->done.release();
  }
  // The GL objects belong to this thread's context: free them here.
  mjv_freeScene(&w.scene);
  w.gl.reset();
}

// Passes of render_tile: every geom, only the static ones (the layer), only the moving ones.
enum Pass { kAll = 0, kStaticOnly = 1, kMovingOnly = 2 };

// Draws tile t from the scene already updated for it, keeping the geoms `pass` asks for (and,
// with culling, only those in view).
void Atlas::render_tile(Worker& w, int t, int pass) {
  const mjrRect viewport{(t % cols_) * cfg_.width, (rows_ - 1 - t / cols_) * cfg_.height, cfg_.width,
                         cfg_.height};
  const mjrContext* con = w.gl->mjr(cam_level_[size_t(t % num_cameras())]);
  if (pass == kAll && !cfg_.cull) {
    mjr_render(viewport, &w.scene, con);
    return;
  }
  mjvGeom* kept = w.visible.data();
  int n = 0;
  if (cfg_.cull) {
    n = visible_geoms(kept, &w.scene, model_.get(), float(cfg_.width) / float(cfg_.height));
  } else {
    std::copy(w.scene.geoms, w.scene.geoms + w.scene.ngeom, kept);
    n = w.scene.ngeom;
  }
  if (pass != kAll) {
    int m = 0;
    for (int i = 0; i < n; ++i) {
      const bool is_static = kept[i].objtype == mjOBJ_GEOM && static_body_[model_->geom_bodyid[kept[i].objid]];
      if (is_static == (pass == kStaticOnly)) kept[m++] = kept[i];
    }
    n = m;
  }
  mjvGeom* all = w.scene.geoms;
  const int nall = w.scene.ngeom;
  w.scene.geoms = kept;
  w.scene.ngeom = n;
  mjr_render(viewport, &w.scene, con);
  w.scene.geoms = all;
  w.scene.ngeom = nall;
}

// The static layer of every tile of this share that uses it: drawn once, at the tile's own place
// (so its pixels match a full draw exactly), then copied out of the window and depth buffers.
void Atlas::build_static_layer(Worker& w) {
  const int c = num_cameras();
  for (int t = w.first; t < w.end; ++t) {
    if (w.layer_of[t - w.first] < 0) continue;
    mjv_updateScene(model_.get(), datas_[t / c], &w.option, &w.perturb, &w.cams[t % c], mjCAT_ALL, &w.scene);
    if (cfg_.decorate) cfg_.decorate(datas_[t / c], &w.scene);
    render_tile(w, t, kStaticOnly);
    glFlush();
  }
  mjr_finish();
  const int tw = cfg_.width, th = cfg_.height;
  const uint8_t* color = w.gl->window_pixels();
  for (int t = w.first; t < w.end; ++t) {
    const int l = w.layer_of[t - w.first];
    if (l < 0) continue;
    const size_t x0 = size_t(t % cols_) * tw;
    const size_t y0 = size_t(rows_ - 1 - t / cols_) * th;
    for (int y = 0; y < th; ++y) {
      const size_t src = (y0 + y) * buf_w_ + x0;
      const size_t dst = (size_t(l) * th + y) * tw;
      std::copy(color + 4 * src, color + 4 * (src + tw), w.layer_rgba.data() + 4 * dst);
      std::copy(w.depth + src, w.depth + src + tw, w.layer_depth.data() + dst);
    }
  }
  w.layer_ready = true;
}

void Atlas::draw_share(Worker& w) {
  const int c = num_cameras();
  if (use_static_ && !w.layer_ready) build_static_layer(w);
  for (int t = w.first; t < w.end; ++t) {
    const int e = t / c;
    const int cam = t % c;
    auto t0 = Clock::now();
    if (!cfg_.share_scene || cam == 0 || t == w.first) {
      mjv_updateScene(model_.get(), datas_[e], &w.option, &w.perturb, &w.cams[cam], mjCAT_ALL, &w.scene);
      if (cfg_.decorate) cfg_.decorate(datas_[e], &w.scene);
    } else {
      mjv_updateCamera(model_.get(), datas_[e], &w.cams[cam], &w.scene);
    }
    auto t1 = Clock::now();
    render_tile(w, t, use_static_ && w.layer_of[t - w.first] >= 0 ? kMovingOnly : kAll);
    if (cfg_.flush_every > 0 && (t - w.first + 1) % cfg_.flush_every == 0 && t + 1 < w.end) glFlush();
    w.t_scene += std::chrono::duration<double>(t1 - t0).count();
    w.t_render += since(t1);
  }
  auto t2 = Clock::now();
  if (cfg_.target == Target::kWindow) {
    mjr_finish();
  } else {
    const mjrRect band{0, w.band_y, cols_ * cfg_.width, w.band_h};
    mjr_readPixels(w.rgb.data(), nullptr, band, w.gl->mjr());
  }
  w.t_finish += since(t2);
}

void Atlas::detile() {
  const int tw = cfg_.width;
  const int th = cfg_.height;
  const size_t plane = size_t(tw) * th;
  const size_t atlas_w = size_t(cols_) * tw;
  const int k = cfg_.contexts;
  tbb::parallel_for(
      tbb::blocked_range<int>(0, tiles_, 4),
      [&](const tbb::blocked_range<int>& r) {
        for (int t = r.begin(); t < r.end(); ++t) {
          // Owner of tile t: the share [tiles*k/K, tiles*(k+1)/K) holding it.
          int owner = int(int64_t(t) * k / tiles_);
          while (t < workers_[owner]->first) --owner;
          while (t >= workers_[owner]->end) ++owner;
          const Worker& w = *workers_[owner];
          const uint8_t* base;
          int px;
          int gl_y0 = (rows_ - 1 - t / cols_) * th;  // GL row of the tile's bottom row
          size_t row_px = atlas_w;
          if (cfg_.target == Target::kWindow) {
            base = w.gl->window_pixels();
            px = 4;
            row_px = size_t(buf_w_);
          } else {
            base = w.rgb.data();
            px = 3;
            gl_y0 -= w.band_y;
          }
          const size_t row_bytes = row_px * px;
          const size_t x0 = size_t(t % cols_) * tw * px;
          uint8_t* dst = obs_.data() + size_t(t) * 3 * plane;
          const int layer = use_static_ ? w.layer_of[t - w.first] : -1;
          if (layer >= 0) {
            // Moving geoms over the static layer: the nearer fragment wins; on a tie the moving
            // one, as it is drawn later in a full draw (glDepthFunc GL_LEQUAL).
            const size_t xd = size_t(t % cols_) * tw;
            for (int y = 0; y < th; ++y) {
              const int gy = gl_y0 + th - 1 - y;
              const uint8_t* src = base + size_t(gy) * row_bytes + x0;
              const uint32_t* dz = w.depth + size_t(gy) * row_px + xd;
              const size_t ly = size_t(layer) * th + (th - 1 - y);
              const uint8_t* lc = w.layer_rgba.data() + ly * tw * 4;
              const uint32_t* lz = w.layer_depth.data() + ly * tw;
              uint8_t* d0 = dst + size_t(y) * tw;
              uint8_t* d1 = d0 + plane;
              uint8_t* d2 = d1 + plane;
              for (int x = 0; x < tw; ++x) {
                const uint8_t* p = dz[x] <= lz[x] ? src + 4 * x : lc + 4 * x;
                d0[x] = p[0];
                d1[x] = p[1];
                d2[x] = p[2];
              }
            }
            continue;
          }
          for (int y = 0; y < th; ++y) {
            const uint8_t* src = base + size_t(gl_y0 + th - 1 - y) * row_bytes + x0;
            uint8_t* d0 = dst + size_t(y) * tw;
            uint8_t* d1 = d0 + plane;
            uint8_t* d2 = d1 + plane;
            for (int x = 0; x < tw; ++x) {
              d0[x] = src[px * x];
              d1[x] = src[px * x + 1];
              d2[x] = src[px * x + 2];
            }
          }
        }
      },
      tbb::simple_partitioner());
}

void Atlas::draw(mjData* const* datas) {
  auto t0 = Clock::now();
  datas_ = datas;
  for (auto& w : workers_) {
    w->t_scene = w->t_render = w->t_finish = 0;
    w->start.release();
  }
  for (size_t i = 0; i < workers_.size(); ++i) sync_->done.acquire();
  for (auto& w : workers_) {
    if (w->error) {
      std::exception_ptr e = w->error;
      w->error = nullptr;
      std::rethrow_exception(e);
    }
    times_.scene += w->t_scene;
    times_.render += w->t_render;
    times_.finish += w->t_finish;
  }
  auto t1 = Clock::now();
  detile();
  times_.detile += since(t1);
  times_.total += since(t0);
  ++times_.draws;
}

std::vector<uint8_t> grid_image(const uint8_t* obs, int n, int c, int h, int w, int& grid_height,
                                int& grid_width) {
  constexpr int kSep = 2;
  const int gw = c * w + (c - 1) * kSep;
  const int gh = n * h + (n - 1) * kSep;
  std::vector<uint8_t> rgb(size_t(gw) * gh * 3, 255);  // (gh, gw, 3)
  const size_t plane = size_t(h) * w;
  for (int e = 0; e < n; ++e) {
    for (int cam = 0; cam < c; ++cam) {
      const uint8_t* img = obs + (size_t(e) * c + cam) * 3 * plane;
      for (int y = 0; y < h; ++y) {
        uint8_t* row = rgb.data() + (size_t(e) * (h + kSep) + y) * gw * 3 + size_t(cam) * (w + kSep) * 3;
        for (int x = 0; x < w; ++x) {
          for (int ch = 0; ch < 3; ++ch) row[3 * x + ch] = img[ch * plane + size_t(y) * w + x];
        }
      }
    }
  }
  grid_height = gh;
  grid_width = gw;
  return rgb;
}

void write_grid_png(const std::string& path, const uint8_t* obs, int n, int c, int h, int w) {
  int gh = 0, gw = 0;
  const std::vector<uint8_t> rgb = grid_image(obs, n, c, h, w, gh, gw);
  write_png(path, rgb.data(), gw, gh);
}

}  // namespace hands::render
