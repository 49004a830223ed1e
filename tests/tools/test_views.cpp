// What the agent sees at reset, checked on pixels of the real scene through the real renderer:
// colour masks of geoms whose colours nothing else in the scene shares.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "envs/batch.hpp"
#include "render/atlas.hpp"

namespace hands {

namespace {

using Mask = std::function<bool(int r, int g, int b)>;

bool cyan(int r, int g, int b) { return g > 70 && b > 70 && r < 60 && g > r + 40; }  // finger pads
bool yellow(int r, int g, int b) { return r > 140 && g > 90 && b < 70 && r - g < 90; }  // button face
bool arm_red(int r, int g, int b) { return r > 70 && g < 45 && b < 45 && r > 2 * g + 30; }
bool green(int r, int g, int b) { return g > 120 && r < 110 && b < 110 && g > r + 50; }  // goal

struct Views {
  int n, c, h, w;
  std::vector<uint8_t> obs;  // (N, C, 3, H, W)
  int count(int env, int cam, const Mask& mask) const {
    int k = 0;
    const size_t plane = static_cast<size_t>(h) * w;
    const uint8_t* img = obs.data() + (static_cast<size_t>(env) * c + cam) * 3 * plane;
    for (size_t p = 0; p < plane; ++p) k += mask(img[p], img[plane + p], img[2 * plane + p]);
    return k;
  }
};

Views render_reset(const std::string& task, envs::Split split, int n) {
  envs::BatchConfig bc;
  bc.task = task;
  bc.num_envs = n;
  bc.split = split;
  envs::Batch batch(bc);
  const std::vector<int> cams = {mj_name2id(batch.model(), mjOBJ_CAMERA, "h"),
                                 mj_name2id(batch.model(), mjOBJ_CAMERA, "3")};
  render::Atlas atlas(batch.model(), n, cams);
  atlas.draw(batch.data());
  // HANDS_VIEWS_PNG=prefix writes what the test looked at, for a person to check.
  if (const char* prefix = std::getenv("HANDS_VIEWS_PNG")) {
    render::write_grid_png(prefix + task + ".png", atlas.obs(), n, 2, atlas.height(), atlas.width());
  }
  return {n, 2, atlas.height(), atlas.width(),
          std::vector<uint8_t>(atlas.obs(), atlas.obs() + atlas.obs_size())};
}

bool has_task(const std::string& name) {
  for (const auto& t : envs::task_names()) {
    if (t == name) return true;
  }
  return false;
}

}  // namespace

TEST(Views, ButtonPressHandSeesGripperAndButtonThirdPersonSeesArm) {
  const Views v = render_reset("button-press", envs::Split::Train, 4);
  for (int e = 0; e < v.n; ++e) {
    EXPECT_GT(v.count(e, 0, cyan), 30) << "h sees the finger pads, env " << e;
    EXPECT_GT(v.count(e, 0, yellow), 15) << "h sees the button's housing face, env " << e;
    EXPECT_GT(v.count(e, 1, arm_red), 60) << "3 sees the arm, env " << e;
    EXPECT_GT(v.count(e, 1, yellow), 15) << "3 sees the button's housing face, env " << e;
  }
}

TEST(Views, ReachHardGoalOnlyInThirdPerson) {
  if (!has_task("reach-hard")) GTEST_SKIP() << "reach-hard is not registered";
  for (envs::Split split : {envs::Split::Train, envs::Split::Test}) {
    const Views v = render_reset("reach-hard", split, 10);
    int seen = 0;
    for (int e = 0; e < v.n; ++e) {
      EXPECT_EQ(v.count(e, 0, green), 0) << "h must not see the goal, env " << e;
      seen += v.count(e, 1, green) > 3;
    }
    // The arm can stand between camera 3 and a goal on its far side; most layouts show it.
    EXPECT_GE(seen, 8) << to_string(split);
  }
}

// The rotation variants' wrist camera is fixed to the hand: the finger pads stay in its picture,
// and yawing the gripper turns the whole picture (the table edge, the peg and the box move), while
// the track camera of the other tasks keeps the world still and only the fingers turn in it.
TEST(Views, RotationVariantsWristViewTurnsWithTheGripper) {
  for (const std::string task : {"peg-insert-side-rot-gripper", "peg-insert-side"}) {
    if (!has_task(task)) continue;
    envs::BatchConfig bc;
    bc.task = task;
    bc.num_envs = 1;
    envs::Batch batch(bc);
    const std::vector<int> cams = {mj_name2id(batch.model(), mjOBJ_CAMERA, "h")};
    render::Atlas atlas(batch.model(), 1, cams);
    atlas.draw(batch.data());
    const std::vector<uint8_t> before(atlas.obs(), atlas.obs() + atlas.obs_size());
    const Views v0{1, 1, atlas.height(), atlas.width(), before};
    mjData* d = batch.data()[0];
    if (batch.action_dim() == 5) {
      std::vector<float> a(5, 0.f);
      a[3] = 1.f;
      for (int t = 0; t < 8; ++t) batch.step(a.data());  // 0.8 rad
    } else {
      mjtNum* q = d->mocap_quat + 4 * batch.robot().mocap;
      q[0] = std::cos(0.4);
      q[3] = std::sin(0.4);
      for (int s = 0; s < 400; ++s) mj_step(batch.model(), d);
      mj_forward(batch.model(), d);
    }
    atlas.draw(batch.data());
    const Views v1{1, 1, atlas.height(), atlas.width(),
                   std::vector<uint8_t>(atlas.obs(), atlas.obs() + atlas.obs_size())};
    // The pads' pixels before and after (their overlap), and the other pixels that changed.
    int changed = 0, total = 0, pads_both = 0, pads_either = 0;
    const size_t plane = static_cast<size_t>(v0.h) * v0.w;
    for (size_t p = 0; p < plane; ++p) {
      const int r0 = v0.obs[p], g0 = v0.obs[plane + p], b0 = v0.obs[2 * plane + p];
      const int r1 = v1.obs[p], g1 = v1.obs[plane + p], b1 = v1.obs[2 * plane + p];
      const bool c0 = cyan(r0, g0, b0), c1 = cyan(r1, g1, b1);
      pads_both += c0 && c1;
      pads_either += c0 || c1;
      if (c0 || c1) continue;
      ++total;
      changed += std::abs(r0 - r1) + std::abs(g0 - g1) + std::abs(b0 - b1) > 40;
    }
    const double share = static_cast<double>(changed) / total;
    const double overlap = pads_either > 0 ? static_cast<double>(pads_both) / pads_either : 0;
    std::printf("%s: pads %d / %d pixels before / after, overlap %.2f; %.0f%% of the other pixels "
                "changed\n",
                task.c_str(), v0.count(0, 0, cyan), v1.count(0, 0, cyan), overlap, 100 * share);
    if (batch.action_dim() == 5) {
      EXPECT_GT(v0.count(0, 0, cyan), 20) << "h sees the finger pads";
      EXPECT_GT(overlap, 0.7) << "the pads stay put in a camera fixed to the hand";
      EXPECT_GT(share, 0.2) << "the world turns in the picture";
    } else {
      EXPECT_LT(overlap, 0.5) << "the pads turn in the track camera's still world";
    }
  }
}

}  // namespace hands
