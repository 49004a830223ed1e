#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <unistd.h>
#include <memory>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "core/files.hpp"
#include "render/atlas.hpp"
#include "render/image_renderer.hpp"

namespace hands::render {
namespace {

constexpr const char* kScene = HANDS_SOURCE_DIR "/tests/render/data/scene.xml";

struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};

// The test scene with `n` envs whose arm and puck sit at different places.
struct World {
  ModelPtr model;
  std::vector<std::unique_ptr<mjData, DataDeleter>> datas;
  std::vector<mjData*> ptrs;

  explicit World(int n) {
    char err[1000] = "";
    model.reset(mj_loadXML(kScene, nullptr, err, sizeof(err)));
    if (!model) throw std::runtime_error(std::string("load ") + kScene + ": " + err);
    for (int e = 0; e < n; ++e) {
      mjData* d = mj_makeData(model.get());
      d->qpos[0] = 0.05 * (e % 5) - 0.1;
      d->qpos[1] = 0.04 * (e % 3) - 0.04;
      d->qpos[2] = 0.3 * e;
      d->qpos[3] += 0.02 * e;  // puck x
      mj_forward(model.get(), d);
      for (const mjWarningStat& w : d->warning) EXPECT_EQ(w.number, 0);
      datas.emplace_back(d);
      ptrs.push_back(d);
    }
  }
  int camera(const char* name) const { return mj_name2id(model.get(), mjOBJ_CAMERA, name); }
};

std::vector<uint8_t> draw_once(World& world, AtlasConfig cfg) {
  Atlas atlas(world.model.get(), int(world.ptrs.size()), {world.camera("front"), world.camera("top_probe")},
              cfg);
  atlas.draw(world.ptrs.data());
  return {atlas.obs(), atlas.obs() + atlas.obs_size()};
}

// How two images (or stacks of them) differ: how many channel values, and by how much at most.
struct Diff {
  int count = 0;
  int max_abs = 0;
};
Diff diff(const uint8_t* a, const uint8_t* b, size_t n) {
  Diff d;
  for (size_t i = 0; i < n; ++i) {
    const int v = std::abs(int(a[i]) - int(b[i]));
    d.count += v != 0;
    d.max_abs = std::max(d.max_abs, v);
  }
  return d;
}
int count_diff(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  return diff(a.data(), b.data(), a.size()).count;
}

TEST(Atlas, ShapeAndTilesDiffer) {
  World world(5);
  Atlas atlas(world.model.get(), 5, {world.camera("front"), world.camera("top_probe")});
  EXPECT_EQ(atlas.obs_size(), size_t(5) * 2 * 3 * 84 * 84);
  EXPECT_EQ(atlas.grid_cols(), 4);
  EXPECT_EQ(atlas.grid_rows(), 3);
  atlas.draw(world.ptrs.data());
  const size_t img = size_t(3) * 84 * 84;
  // Envs differ in state, so their front views differ; a view is not blank.
  EXPECT_NE(std::memcmp(atlas.obs(), atlas.obs() + 2 * img, img), 0);
  int nonzero = 0;
  for (size_t i = 0; i < img; ++i) nonzero += atlas.obs()[i] != 0;
  EXPECT_GT(nonzero, int(img / 2));
  EXPECT_EQ(atlas.times().draws, 1);
}

TEST(Atlas, DeterministicAcrossRunsContextsAndTargets) {
  World world(7);  // 14 tiles: shares split mid-env with 2 and 3 contexts
  AtlasConfig base;  // defaults: 2 contexts, flush every 4 tiles, culling, static layer
  const std::vector<uint8_t> ref = draw_once(world, base);

  Atlas atlas(world.model.get(), 7, {world.camera("front"), world.camera("top_probe")}, base);
  for (int run = 0; run < 3; ++run) {
    atlas.draw(world.ptrs.data());
    EXPECT_EQ(std::memcmp(atlas.obs(), ref.data(), ref.size()), 0) << "run " << run;
  }
  for (int contexts : {1, 3}) {
    AtlasConfig cfg = base;
    cfg.contexts = contexts;
    EXPECT_EQ(count_diff(draw_once(world, cfg), ref), 0) << contexts << " contexts";
  }
  AtlasConfig flushed = base;
  flushed.flush_every = 1;
  EXPECT_EQ(count_diff(draw_once(world, flushed), ref), 0) << "flush every tile";
  flushed.flush_every = 3;
  flushed.contexts = 2;
  EXPECT_EQ(count_diff(draw_once(world, flushed), ref), 0) << "flush every 3 tiles, 2 contexts";
  AtlasConfig unculled = base;
  unculled.cull = false;
  EXPECT_EQ(count_diff(draw_once(world, unculled), ref), 0) << "cull off";
  AtlasConfig plain = unculled;
  plain.static_layer = false;
  EXPECT_EQ(count_diff(draw_once(world, plain), ref), 0) << "cull and static layer off";
  AtlasConfig unshared = base;
  unshared.share_scene = false;
  EXPECT_EQ(count_diff(draw_once(world, unshared), ref), 0) << "share_scene off";
  // The FBO is a different render target for llvmpipe; its pixels may differ by one level in a
  // few values (same rounding as in TileMatchesCameraRenderedAlone), never more. It keeps one
  // tessellation level (render/lod.hpp), so it is compared with a window atlas drawn alike.
  AtlasConfig fbo = base;
  fbo.target = Target::kOffscreen;
  fbo.lod.tessellation = false;
  AtlasConfig window_one_level = base;
  window_one_level.lod.tessellation = false;
  const std::vector<uint8_t> one_level = draw_once(world, window_one_level);
  const std::vector<uint8_t> fbo_ref = draw_once(world, fbo);
  const Diff d = diff(fbo_ref.data(), one_level.data(), ref.size());
  EXPECT_LE(d.max_abs, 1);
  EXPECT_LE(d.count, int(ref.size() / 100));
  fbo.contexts = 2;
  EXPECT_EQ(count_diff(draw_once(world, fbo), fbo_ref), 0) << "offscreen FBO, 2 contexts";
}

TEST(Atlas, TileMatchesCameraRenderedAlone) {
  World world(6);
  const std::vector<int> cams = {world.camera("front"), world.camera("top_probe")};
  const std::vector<uint8_t> tiles = draw_once(world, {});
  ImageRenderer alone(world.model.get(), 84, 84);
  std::vector<uint8_t> img(size_t(3) * 84 * 84);
  int worst_count = 0;
  // A tile is drawn at an offset in a large framebuffer, the image alone at the origin of a small
  // one. llvmpipe interpolates colours from window coordinates in fp32, so a few values land one
  // level apart (measured: < 0.1 % of values, never more than 1). Identical up to that rounding.
  for (int e = 0; e < 6; ++e) {
    for (int c = 0; c < 2; ++c) {
      alone.render(img.data(), world.ptrs[e], cams[c]);
      const Diff d = diff(tiles.data() + (size_t(e) * 2 + c) * img.size(), img.data(), img.size());
      EXPECT_LE(d.max_abs, 1) << "env " << e << " camera " << c;
      EXPECT_LE(d.count, int(img.size() / 200)) << "env " << e << " camera " << c;
      worst_count = std::max(worst_count, d.count);
    }
  }
  RecordProperty("worst_differing_values", worst_count);
}

// Culling and the static layer must not change a pixel: on the project's real scene (if present),
// every camera of perturbed states, against a plain draw, also with the aspect of a non-square tile
// and over several steps (the layer is built on the first).
TEST(Atlas, CullingAndStaticLayerKeepImagesOfRealScene) {
  const std::string path = HANDS_SOURCE_DIR "/envs/assets/button_press.xml";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not present";
  char err[1000] = "";
  ModelPtr model(mj_loadXML(path.c_str(), nullptr, err, sizeof(err)));
  ASSERT_TRUE(model) << err;
  std::vector<std::unique_ptr<mjData, DataDeleter>> datas;
  std::vector<mjData*> ptrs;
  for (int e = 0; e < 4; ++e) {
    mjData* d = mj_makeData(model.get());
    for (int i = 0; i < model->nq; ++i) d->qpos[i] += 0.1 * std::sin(1.7 * i + e);
    mj_forward(model.get(), d);
    datas.emplace_back(d);
    ptrs.push_back(d);
  }
  std::vector<int> cams;
  for (int c = 0; c < model->ncam; ++c) cams.push_back(c);
  for (int w : {84, 120, 90}) {  // 90: grid rows of 360 px in a 368-px buffer
    AtlasConfig on;
    on.width = w;
    AtlasConfig off = on;
    off.cull = false;
    off.static_layer = false;
    Atlas a(model.get(), 4, cams, on), b(model.get(), 4, cams, off);
    int layered = 0;
    for (int c = 0; c < int(cams.size()); ++c) layered += a.uses_static_layer(c);
    EXPECT_GT(layered, 0) << "no fixed camera uses the static layer";
    EXPECT_FALSE(b.uses_static_layer(0));
    for (int step = 0; step < 2; ++step) {
      for (mjData* d : ptrs) {
        d->qpos[0] += 0.05;
        mj_forward(model.get(), d);
      }
      a.draw(ptrs.data());
      b.draw(ptrs.data());
      EXPECT_EQ(diff(a.obs(), b.obs(), a.obs_size()).count, 0) << "width " << w << " step " << step;
    }
  }
}

TEST(Atlas, TopRowFirst) {
  World world(1);
  Atlas atlas(world.model.get(), 1, {world.camera("top_probe")});
  atlas.draw(world.ptrs.data());
  const uint8_t* r = atlas.obs();
  const uint8_t* g = r + 84 * 84;
  const uint8_t* b = g + 84 * 84;
  auto red_in_rows = [&](int y0, int y1) {
    int n = 0;
    for (int y = y0; y < y1; ++y) {
      for (int x = 0; x < 84; ++x) {
        const int i = y * 84 + x;
        n += r[i] > 150 && g[i] < 60 && b[i] < 60;
      }
    }
    return n;
  };
  EXPECT_GT(red_in_rows(0, 28), 200);
  EXPECT_EQ(red_in_rows(42, 84), 0);
}

TEST(Atlas, RejectsBadArguments) {
  World world(1);
  EXPECT_THROW(Atlas(world.model.get(), 1, {99}), std::exception);
  EXPECT_THROW(Atlas(world.model.get(), 0, {0}), std::exception);
  AtlasConfig cfg;
  cfg.contexts = 0;
  EXPECT_THROW(Atlas(world.model.get(), 1, {0, 1}, cfg), std::exception);
  cfg.contexts = 5;
  EXPECT_EQ(Atlas(world.model.get(), 1, {0, 1}, cfg).config().contexts, 2);
}

TEST(GridPng, WritesValidPngOfGridSize) {
  const int n = 3, c = 2, h = 10, w = 12;
  std::vector<uint8_t> obs(size_t(n) * c * 3 * h * w);
  for (size_t i = 0; i < obs.size(); ++i) obs[i] = uint8_t(i * 7);
  const std::string path =
      (std::filesystem::temp_directory_path() / ("hands_grid_" + std::to_string(::getpid()) + ".png")).string();
  write_grid_png(path, obs.data(), n, c, h, w);
  const std::string bytes = read_file(path);
  std::filesystem::remove(path);
  ASSERT_GT(bytes.size(), 33u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  EXPECT_EQ(bytes.substr(12, 4), "IHDR");
  auto be32 = [&](size_t at) {
    return (uint32_t(uint8_t(bytes[at])) << 24) | (uint32_t(uint8_t(bytes[at + 1])) << 16) |
           (uint32_t(uint8_t(bytes[at + 2])) << 8) | uint32_t(uint8_t(bytes[at + 3]));
  };
  EXPECT_EQ(be32(16), uint32_t(c * w + (c - 1) * 2));
  EXPECT_EQ(be32(20), uint32_t(n * h + (n - 1) * 2));
}

}  // namespace
}  // namespace hands::render
