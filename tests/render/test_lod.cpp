#define GL_GLEXT_PROTOTYPES 1  // glBeginQuery: libOSMesa exports the GL entry points
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "core/rng.hpp"
#include "envs/batch.hpp"
#include "render/atlas.hpp"
#include "render/image_renderer.hpp"
#include "render/lod.hpp"

namespace hands::render {
namespace {

ModelPtr load(const std::string& name) {
  const std::string path = HANDS_SOURCE_DIR "/envs/assets/" + name;
  char err[1000] = "";
  ModelPtr m(mj_loadXML(path.c_str(), nullptr, err, sizeof(err)));
  if (!m) throw std::runtime_error("load " + path + ": " + err);
  return m;
}

double psnr(const uint8_t* a, const uint8_t* b, size_t n) {
  double se = 0;
  for (size_t i = 0; i < n; ++i) {
    const double d = double(a[i]) - double(b[i]);
    se += d * d;
  }
  return se == 0 ? INFINITY : 10 * std::log10(255.0 * 255.0 * double(n) / se);
}

TEST(Lod, FixedFarCameraIsCoarserMovingCameraKeepsModelQuality) {
  ModelPtr m = load("button_press.xml");
  const Quality full = model_quality(m.get());
  const int h = mj_name2id(m.get(), mjOBJ_CAMERA, "h");
  const int third = mj_name2id(m.get(), mjOBJ_CAMERA, "3");
  LodConfig lod;
  EXPECT_EQ(camera_quality(m.get(), third, 84, 84, lod), full);  // tessellation is off by default
  lod.tessellation = true;
  EXPECT_EQ(camera_quality(m.get(), h, 84, 84, lod), full);  // on the hand: moves
  const Quality q3 = camera_quality(m.get(), third, 84, 84, lod);
  EXPECT_LT(q3.numslices, full.numslices);
  EXPECT_LT(q3.numstacks, full.numstacks);
  EXPECT_EQ(q3.numquads, full.numquads);
  // A looser bound is coarser still (down to the minimum), a tighter one back at the model's.
  lod.max_error_px = 3;
  EXPECT_LT(camera_quality(m.get(), third, 84, 84, lod).numslices, q3.numslices);
  lod.max_error_px = 0.01f;
  EXPECT_EQ(camera_quality(m.get(), third, 84, 84, lod), full);
  // A larger image needs more slices for the same pixel error.
  lod.max_error_px = 1.0f;
  EXPECT_GT(camera_quality(m.get(), third, 336, 336, lod).numslices, q3.numslices);
  lod.enabled = false;
  EXPECT_EQ(camera_quality(m.get(), third, 84, 84, lod), full);
  lod = {};
  lod.tessellation = true;
  lod.max_error_px = 0;
  EXPECT_THROW(camera_quality(m.get(), third, 84, 84, lod), std::exception);
}

// Primitives mjr_render submits for the floor plane alone, from camera "3" (GL query).
GLuint floor_primitives(const mjModel* model) {
  GlContext gl(model, 84, 84, Target::kWindow);
  mjvScene scene;
  mjv_defaultScene(&scene);
  mjv_makeScene(model, &scene, 1000);
  apply_scene_flags(&scene);
  mjvOption opt;
  mjv_defaultOption(&opt);
  mjvPerturb pert;
  mjv_defaultPerturb(&pert);
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = mj_name2id(model, mjOBJ_CAMERA, "3");
  mjData* d = mj_makeData(model);
  mj_forward(model, d);
  mjv_updateScene(model, d, &opt, &pert, &cam, mjCAT_ALL, &scene);
  const int floor = mj_name2id(model, mjOBJ_GEOM, "floor");
  mjvGeom* own = scene.geoms;
  const int nown = scene.ngeom;
  for (int i = 0; i < scene.ngeom; ++i) {
    if (scene.geoms[i].objtype == mjOBJ_GEOM && scene.geoms[i].objid == floor) {
      scene.geoms = own + i;
      scene.ngeom = 1;
      break;
    }
  }
  EXPECT_EQ(scene.ngeom, 1);
  GLuint q = 0, prims = 0;
  glGenQueries(1, &q);
  glBeginQuery(GL_PRIMITIVES_GENERATED, q);
  mjr_render({0, 0, 84, 84}, &scene, gl.mjr());
  glEndQuery(GL_PRIMITIVES_GENERATED);
  glGetQueryObjectuiv(q, GL_QUERY_RESULT, &prims);
  glDeleteQueries(1, &q);
  scene.geoms = own;
  scene.ngeom = nown;
  mj_deleteData(d);
  mjv_freeScene(&scene);
  return prims;
}

TEST(Lod, FlatPlaneIsOneCellAndOnlyWithDirectionalLights) {
  ModelPtr m = load("button_press.xml");
  ModelPtr r = copy_render_model(m.get(), 84, 84);
  ASSERT_TRUE(planes_may_be_flat(r.get()));
  const GLuint full = floor_primitives(r.get());
  flatten_planes(r.get());
  const GLuint flat = floor_primitives(r.get());
  EXPECT_GT(full, 100u);  // the 6 x 6 m floor at 0.1 m spacing
  EXPECT_LE(flat, 4u);
  // A spot light makes the per-vertex lighting vary over the plane: no flattening.
  ModelPtr spot = copy_render_model(m.get(), 84, 84);
  spot->light_directional[0] = 0;
  EXPECT_FALSE(planes_may_be_flat(spot.get()));
}

// A batch of 8 envs of `task` a few random steps after reset.
std::unique_ptr<envs::Batch> moved_batch(const std::string& task) {
  envs::BatchConfig c;
  c.task = task;
  c.num_envs = 8;
  auto b = std::make_unique<envs::Batch>(c);
  std::vector<float> a(size_t(c.num_envs) * b->action_dim());
  Rng rng(5, 5);
  for (int s = 0; s < 12; ++s) {
    for (float& v : a) v = 2 * float(rng.uniform()) - 1;
    b->step(a.data());
  }
  return b;
}

// Images with level of detail against full detail, per task and camera, through the baseline
// renderer; and the atlas draws the same level of detail as the baseline. Bounds from the
// measured values (printed): flat planes (the default) only change rounding (>= 60 dB); the far
// camera's coarser tessellation (lod.tessellation) moves outlines by <= 1 px (3: >= 30 dB).
TEST(Lod, ImagesCloseToFullDetailPerTaskAndCamera) {
  const size_t img = size_t(3) * 84 * 84;
  for (const std::string& task : envs::task_names()) {
    auto batch = moved_batch(task);
    const mjModel* m = batch->model();
    const int n = batch->size();
    for (const char* cname : {"h", "3"}) {
      const int cam = mj_name2id(m, mjOBJ_CAMERA, cname);
      ASSERT_GE(cam, 0) << task << " " << cname;
      LodConfig off, tess;
      off.enabled = false;
      tess.tessellation = true;
      ImageRenderer full(m, 84, 84, false, off);
      ImageRenderer planes(m, 84, 84, false);
      ImageRenderer lod(m, 84, 84, false, tess);
      std::vector<uint8_t> a(img * n), p(img * n), b(img * n);
      for (int e = 0; e < n; ++e) {
        full.render(a.data() + img * e, batch->data()[e], cam);
        planes.render(p.data() + img * e, batch->data()[e], cam);
        lod.render(b.data() + img * e, batch->data()[e], cam);
      }
      const double pp = psnr(a.data(), p.data(), a.size());
      const double pt = psnr(a.data(), b.data(), a.size());
      std::printf("PSNR vs full detail %-28s %-2s flat planes %6.1f dB, + tessellation %6.1f dB\n", task.c_str(),
                  cname, pp, pt);
      EXPECT_GE(pp, 60.0) << task << " " << cname;
      EXPECT_GE(pt, std::string(cname) == "h" ? 60.0 : 30.0) << task << " " << cname;
      if (std::string(cname) == "3") {
        EXPECT_LT(pt, 80.0) << task << ": the far camera's tessellation changed nothing";
      }

      // The atlas with the same level of detail: tiles match the baseline up to rounding.
      AtlasConfig ac;
      ac.lod = tess;
      Atlas atlas(m, n, {cam}, ac);
      atlas.draw(batch->data());
      int differ = 0, max_abs = 0;
      for (size_t i = 0; i < b.size(); ++i) {
        const int d = std::abs(int(atlas.obs()[i]) - int(b[i]));
        differ += d != 0;
        max_abs = std::max(max_abs, d);
      }
      // Tiles sit at offsets in a larger buffer, so llvmpipe's fp32 window coordinates round
      // differently: values off by 1, and now and then an edge pixel covered by the neighbour
      // geom (measured: up to 0.04 % of values, at full detail and with LOD alike).
      std::printf("  atlas vs baseline, same LOD: %d of %zu values differ (max %d)\n", differ, b.size(), max_abs);
      EXPECT_LE(differ, int(b.size() / 500)) << task << " " << cname;
      EXPECT_GE(psnr(atlas.obs(), b.data(), b.size()), 40.0) << task << " " << cname;

      // The default atlas (flat planes, static layer composited by depth) against the atlas at
      // full detail: what training sees with and without level of detail.
      AtlasConfig fc;
      fc.lod.enabled = false;
      Atlas atlas_full(m, n, {cam}, fc), atlas_default(m, n, {cam});
      atlas_full.draw(batch->data());
      atlas_default.draw(batch->data());
      int changed = 0;
      for (size_t i = 0; i < b.size(); ++i) changed += atlas_full.obs()[i] != atlas_default.obs()[i];
      // Measured: identical but for one edge pixel (3 values) of button-press's wrist view.
      std::printf("  default atlas vs full detail: %d values differ\n", changed);
      EXPECT_LE(changed, int(b.size() / 2000)) << task << " " << cname;
      EXPECT_GE(psnr(atlas_full.obs(), atlas_default.obs(), b.size()), 45.0) << task << " " << cname;
    }
  }
}

}  // namespace
}  // namespace hands::render
