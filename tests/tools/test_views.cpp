// What the agent sees at reset, checked on pixels of the real scene through the real renderer:
// colour masks of geoms whose colours nothing else in the scene shares.
#include <gtest/gtest.h>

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

}  // namespace hands
