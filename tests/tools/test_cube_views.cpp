// What the agent sees in the cube-grasping suite, checked on pixels of the real scene through the
// real renderer, and the atlas drawing per-env shifts (table height, textures, distractors): a
// tile equals the same env rendered alone, with the atlas's culling and static layer on.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "envs/batch.hpp"
#include "render/atlas.hpp"
#include "render/image_renderer.hpp"

namespace hands {

namespace {

using Mask = std::function<bool(int r, int g, int b)>;

// The cube: its tint (170, 100, 30)/255 on a dark grunge texture, lit: dark orange-brown.
bool cube_brown(int r, int g, int b) { return r > 25 && r < 150 && r > g + 12 && g > b + 5 && r > 2 * b + 10; }
// The default table top: light wood.
bool wood(int r, int g, int b) { return r > 150 && g > 125 && b > 90 && r > b + 30 && r - g < 45; }
// The arm's white links, lit (ambient 0.6 + diffuse 0.35 of 0.93: at least ~140); the grey floor
// and the back wall stay darker, the wood is red-shifted.
bool white(int r, int g, int b) {
  return r > 135 && g > 135 && b > 135 && std::abs(r - b) < 15 && std::abs(r - g) < 15;
}
// The fingers: dark grey.
bool finger_grey(int r, int g, int b) { return r < 70 && g < 70 && b < 75 && std::abs(r - b) < 15 && r > 8; }
bool pure_red(int r, int g, int b) { return r > 120 && g < 40 && b < 40; }

struct Views {
  int n = 0, c = 2, h = 84, w = 84;
  std::vector<uint8_t> obs;  // (N, C, 3, H, W)
  const uint8_t* image(int env, int cam) const {
    return obs.data() + (static_cast<size_t>(env) * c + cam) * 3 * h * w;
  }
  int count(int env, int cam, const Mask& mask, int r0 = 0, int r1 = 84, int c0 = 0, int c1 = 84) const {
    const size_t plane = static_cast<size_t>(h) * w;
    const uint8_t* img = image(env, cam);
    int k = 0;
    for (int y = r0; y < r1; ++y) {
      for (int x = c0; x < c1; ++x) {
        const size_t p = static_cast<size_t>(y) * w + x;
        k += mask(img[p], img[plane + p], img[2 * plane + p]);
      }
    }
    return k;
  }
};

render::AtlasConfig decorated(const envs::Batch& b) {
  render::AtlasConfig rc;
  const envs::Task* task = &b.task();
  const mjModel* m = b.model();
  rc.decorate = [task, m](const mjData* d, mjvScene* s) { task->decorate_scene(m, d, s); };
  return rc;
}

std::vector<int> cameras(const mjModel* m) {
  return {mj_name2id(m, mjOBJ_CAMERA, "h"), mj_name2id(m, mjOBJ_CAMERA, "3")};
}

Views draw(envs::Batch& b, const std::string& png) {
  render::Atlas atlas(b.model(), b.size(), cameras(b.model()), decorated(b));
  atlas.draw(b.data());
  if (const char* prefix = std::getenv("HANDS_VIEWS_PNG")) {
    render::write_grid_png(prefix + png + ".png", atlas.obs(), b.size(), 2, 84, 84);
  }
  Views v;
  v.n = b.size();
  v.obs.assign(atlas.obs(), atlas.obs() + atlas.obs_size());
  return v;
}

envs::BatchConfig config(int n, const std::string& shift) {
  envs::BatchConfig c;
  c.task = "cube-grasp";
  c.num_envs = n;
  c.seed = 3;
  c.shift = shift;
  return c;
}

}  // namespace

// CUBE.md section 3: just before the grasp the hand camera shows the fingertips at its top and the
// cube between them, below; the fingers close along the image's x.
TEST(CubeViews, HandCameraSeesTheCubeBetweenTheFingersBeforeTheGrasp) {
  const int n = 6;
  envs::Batch b(config(n, ""));
  std::vector<float> a(n * 4);
  std::vector<uint8_t> caught(n, 0);
  // Step the expert until it closes on the cube (its "stop and close" action), then look.
  for (int t = 0; t < 12; ++t) {
    b.expert_actions(a.data());
    bool any_closing = false;
    for (int i = 0; i < n; ++i) any_closing = any_closing || (a[i * 4 + 3] == -1.f && !caught[i]);
    if (any_closing) {
      const Views v = draw(b, "cube-hand-before-grasp");
      for (int i = 0; i < n; ++i) {
        if (a[i * 4 + 3] != -1.f || caught[i]) continue;
        caught[i] = 1;
        // The grasp point sits above the image's centre (the camera looks 10 cm below it): the
        // cube fills the top middle, between the two fingers at its sides.
        EXPECT_GT(v.count(i, 0, cube_brown, 0, 40, 28, 56), 250) << "cube between the fingers, env " << i;
        EXPECT_LT(v.count(i, 0, cube_brown, 50, 84, 0, 84), 20) << "nothing brown below, env " << i;
        const int left = v.count(i, 0, finger_grey, 0, 40, 0, 30), right = v.count(i, 0, finger_grey, 0, 40, 54, 84);
        EXPECT_GT(left, 40) << "left finger, env " << i;
        EXPECT_GT(right, 40) << "right finger, env " << i;
      }
    }
    b.step(a.data());
  }
  for (int i = 0; i < n; ++i) EXPECT_TRUE(caught[i]) << "the expert never closed, env " << i;
}

// The third-person camera sees the arm, the cube and the table at every table height.
TEST(CubeViews, ThirdPersonSeesArmCubeAndTableAtEveryHeight) {
  for (const std::string shift : {"train", "height-0.10", "height-0.05", "height+0.05", "height+0.10"}) {
    envs::Batch b(config(4, shift));
    const Views v = draw(b, "cube-3-" + shift);
    for (int i = 0; i < 4; ++i) {
      EXPECT_GT(v.count(i, 1, white), 40) << "arm, " << shift << " env " << i;
      EXPECT_GT(v.count(i, 1, cube_brown), 8) << "cube, " << shift << " env " << i;
      EXPECT_GT(v.count(i, 1, wood), 1500) << "table, " << shift << " env " << i;
    }
  }
}

// Per-env shifts in one atlas: tables at different heights, textured tables and coloured
// distractors side by side, each tile equal to its env rendered alone (up to llvmpipe's rounding,
// as Atlas.TileMatchesCameraRenderedAlone), with culling and the static layer on.
TEST(CubeViews, MixedShiftTileEqualsTheEnvRenderedAlone) {
  const auto task = envs::make_task("cube-grasp");
  std::vector<envs::Layout> layouts;
  for (const char* s : {"height-0.10", "textures-test", "distractors-mix", "height+0.10", "textures-train",
                               "distractors-red", "train", "distractors-white"}) {
    layouts.push_back(envs::fixed_layouts(*task, envs::Split::Test, 1, s).front());
  }
  envs::BatchConfig c = config(int(layouts.size()), "");
  c.fixed_layouts = layouts;
  envs::Batch b(c);
  const std::vector<int> cams = cameras(b.model());
  render::AtlasConfig rc = decorated(b);
  render::Atlas atlas(b.model(), b.size(), cams, rc);
  ASSERT_TRUE(atlas.uses_static_layer(1)) << "camera 3 draws the static floor once";
  std::vector<float> a(b.size() * 4);
  render::ImageRenderer alone(b.model(), 84, 84);
  alone.set_decorate(rc.decorate);
  std::vector<uint8_t> img(size_t(3) * 84 * 84);
  for (int step = 0; step < 3; ++step) {  // the static layer is built on the first draw
    atlas.draw(b.data());
    for (int e = 0; e < b.size(); ++e) {
      for (int k = 0; k < 2; ++k) {
        alone.render(img.data(), b.data()[e], cams[k]);
        const uint8_t* tile = atlas.obs() + (size_t(e) * 2 + k) * img.size();
        // Values off by more than llvmpipe's rounding of 1: at most one pixel (3 values), a
        // silhouette pixel whose centre lies on an edge, which the window buffer and the single
        // render can round either way (seen once: a finger edge in camera 3 of the height-0.10
        // env after one step with the drift; the same with culling, level of detail and the
        // static layer off). A culled or mis-composited geom changes more than one pixel.
        int count = 0, off = 0;
        for (size_t p = 0; p < img.size(); ++p) {
          const int d = std::abs(int(tile[p]) - int(img[p]));
          count += d != 0;
          off += d > 1;
        }
        EXPECT_LE(off, 3) << "env " << e << " camera " << k << " step " << step;
        EXPECT_LE(count, int(img.size() / 200)) << "env " << e << " camera " << k << " step " << step;
      }
    }
    b.expert_actions(a.data());
    b.step(a.data());
  }
  // And the shifts show: a held-out texture replaces the wood; red distractors are drawn where
  // the base task draws none (over 8 layouts: some put all three beside the camera's view).
  atlas.draw(b.data());
  Views v;
  v.n = b.size();
  v.obs.assign(atlas.obs(), atlas.obs() + atlas.obs_size());
  EXPECT_LT(v.count(1, 1, wood), v.count(6, 1, wood) / 2) << "a held-out texture replaces the wood";
  int red = 0, red_base = 0;
  for (const char* s : {"distractors-red", "train"}) {
    envs::BatchConfig rcfg = config(8, "");
    rcfg.fixed_layouts = envs::fixed_layouts(*task, envs::Split::Test, 8, s);
    envs::Batch rb(rcfg);
    const Views rv = draw(rb, std::string("cube-red-") + s);
    for (int e = 0; e < 8; ++e) {
      for (int k = 0; k < 2; ++k) (std::string(s) == "train" ? red_base : red) += rv.count(e, k, pure_red);
    }
  }
  EXPECT_GT(red, 200) << "red distractors seen";
  EXPECT_EQ(red_base, 0) << "no distractors in the base task";
}

}  // namespace hands
