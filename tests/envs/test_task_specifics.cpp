// What is particular to single tasks: reach-hard's vertical lock and hidden goal, the coin flips,
// soccer's ball-goal distance, the rotation variants, and (for every task) that the reward's top
// band and the success test are one and the same.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "envs/batch.hpp"
#include "envs/reward.hpp"

namespace hands::envs {

namespace {

// True if any point of the sphere (centre c, radius r) projects inside camera `cam`'s picture
// (square, vertical field of view fovy), in front of the camera.
bool sphere_in_view(const mjModel* m, const mjData* d, int cam, const Vec3& c, double r) {
  const mjtNum* pos = d->cam_xpos + 3 * cam;
  const mjtNum* mat = d->cam_xmat + 9 * cam;  // columns: the camera's x, y, z axes in world
  const double t = std::tan(0.5 * m->cam_fovy[cam] * M_PI / 180.0);
  for (int i = -1; i <= 1; ++i) {
    for (int j = -1; j <= 1; ++j) {
      for (int k = -1; k <= 1; ++k) {
        const double n = std::sqrt(double(i * i + j * j + k * k));
        const double s = n > 0 ? r / n : 0;
        const double w[3] = {c[0] + s * i - pos[0], c[1] + s * j - pos[1], c[2] + s * k - pos[2]};
        double v[3];
        for (int a = 0; a < 3; ++a) v[a] = mat[a] * w[0] + mat[3 + a] * w[1] + mat[6 + a] * w[2];
        const double depth = -v[2];
        if (depth > 0 && std::abs(v[0]) <= t * depth && std::abs(v[1]) <= t * depth) return true;
      }
    }
  }
  return false;
}

Batch make_batch(const std::string& task, int n, Split split = Split::Train, int repeat = 2) {
  BatchConfig c;
  c.task = task;
  c.num_envs = n;
  c.seed = 5;
  c.split = split;
  c.action_repeat = repeat;
  return Batch(c);
}

}  // namespace

TEST(ReachHard, HandCannotMoveVertically) {
  Batch batch = make_batch("reach-hard", 4);
  std::vector<float> a(4 * 4, 0.f);
  for (float dz : {1.f, -1.f}) {
    std::vector<float> z0(4);
    for (int i = 0; i < 4; ++i) z0[i] = batch.proprio()[4 * i + 2];
    for (int t = 0; t < 30; ++t) {
      for (int i = 0; i < 4; ++i) {
        a[4 * i + 0] = 0.3f * float(i % 2 ? 1 : -1);  // sideways too: the lock holds while moving
        a[4 * i + 2] = dz;
      }
      batch.step(a.data());
      for (int i = 0; i < 4; ++i) EXPECT_NEAR(batch.proprio()[4 * i + 2], z0[i], 2e-3);
    }
  }
}

// AUDIT-TASKS.md (corrections): in the authors' reach-hard the hand rests at z ~ 0.0463 (their
// weld sags under the arm), the tcp 4.5 cm lower, so with the goal at z 0.05 the 0.06 success
// radius leaves 3.5 cm in xy. Ours rests at 0.0494 (the fingertips stop it going lower), so the
// radius is chosen to leave the same 3.5 cm: a goal 3.4 cm beside the resting tcp (in xy) is a
// success, one 3.6 cm beside it is not, at reset and after moving.
TEST(ReachHard, SuccessRadiusLeavesTheAuthors35MillimetresInXy) {
  for (const bool moved : {false, true}) {
    for (const double dxy : {0.034, 0.036}) {
      BatchConfig probe;
      probe.task = "reach-hard";
      probe.num_envs = 1;
      probe.action_repeat = 1;
      Batch first(probe);
      std::vector<float> a = {0.5f, 0.f, 0.f, -1.f};
      if (moved) {
        for (int t = 0; t < 10; ++t) first.step(a.data());
        a[0] = 0;
        for (int t = 0; t < 10; ++t) first.step(a.data());
      }
      const double hand_z = first.robot().hand(first.data()[0])[2];
      EXPECT_NEAR(hand_z, 0.0494, 0.0007) << "moved " << moved;
      const Vec3 tcp = first.robot().tcp(first.data()[0]);
      // The goal at its height, z 0.05, dxy beside the tcp in x; the success test on that state.
      mjData* d = first.data()[0];
      const int goal = first.model()->body_mocapid[mj_name2id(first.model(), mjOBJ_BODY, "goal")];
      d->mocap_pos[3 * goal + 0] = tcp[0] + dxy;
      d->mocap_pos[3 * goal + 1] = tcp[1];
      d->mocap_pos[3 * goal + 2] = 0.05;
      EXPECT_EQ(first.task().success(first.model(), d, first.robot()), dxy < 0.035)
          << "dxy " << dxy << ", moved " << moved << ", tcp z " << tcp[2];
    }
  }
}

// At reset the goal lies outside the hand camera's view (every layout) and inside the third-person
// camera's (train layouts; a test goal on the right side far towards -x leaves view 3's frame, with
// the authors' camera pose as with ours).
TEST(ReachHard, GoalHiddenFromHandCameraVisibleFromThirdPerson) {
  for (Split split : {Split::Train, Split::Test}) {
    Batch batch = make_batch("reach-hard", 16, split);
    const mjModel* m = batch.model();
    const int goal = mj_name2id(m, mjOBJ_BODY, "goal");
    const int cam_h = mj_name2id(m, mjOBJ_CAMERA, "h"), cam_3 = mj_name2id(m, mjOBJ_CAMERA, "3");
    ASSERT_GE(goal, 0);
    for (int i = 0; i < batch.size(); ++i) {
      const mjData* d = batch.data()[i];
      const Vec3 c = {d->xpos[3 * goal], d->xpos[3 * goal + 1], d->xpos[3 * goal + 2]};
      EXPECT_FALSE(sphere_in_view(m, d, cam_h, c, 0.03)) << to_string(split) << " env " << i;
      if (split == Split::Train) {
        EXPECT_TRUE(sphere_in_view(m, d, cam_3, c, 0.0)) << "env " << i;
      }
    }
  }
}

TEST(CoinFlips, BothSidesComeUp) {
  for (const char* name : {"reach-hard", "peg-insert-side-hard"}) {
    auto task = make_task(name);
    Rng rng(1, 2);
    for (Split split : {Split::Train, Split::Test}) {
      int sides[2] = {0, 0};
      for (int i = 0; i < 400; ++i) {
        const Layout l = task->sample_layout(rng, split);
        ASSERT_TRUE(l.flip == 0 || l.flip == 1);
        sides[l.flip] += 1;
        // Left is behind the hand's start (y > 0.6), right in front of it.
        EXPECT_EQ(l.pos[0][1] > 0.6, l.flip == 0) << name;
      }
      EXPECT_GT(sides[0], 150) << name << " " << to_string(split);
      EXPECT_GT(sides[1], 150) << name << " " << to_string(split);
    }
  }
}

TEST(Soccer, BallAndGoalAtLeast15cmApart) {
  auto task = make_task("soccer");
  Rng rng(7, 8);
  for (Split split : {Split::Train, Split::Test}) {
    for (int i = 0; i < 2000; ++i) {
      const Layout l = task->sample_layout(rng, split);
      EXPECT_GE(std::hypot(l.pos[0][0] - l.pos[1][0], l.pos[0][1] - l.pos[1][1]), 0.15);
    }
  }
}

TEST(RotationVariants, ActionProprioAndStartPoses) {
  Batch gripper = make_batch("peg-insert-side-rot-gripper", 2);
  Batch peg = make_batch("peg-insert-side-rot-peg", 2);
  EXPECT_EQ(gripper.action_dim(), 5);
  EXPECT_EQ(gripper.proprio_dim(), 4);
  EXPECT_EQ(peg.action_dim(), 5);
  EXPECT_EQ(peg.proprio_dim(), 8);
  const auto yaw = [](const mjtNum* q) {
    return std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
  };
  const int hand = gripper.robot().hand_body;
  const int peg_body = mj_name2id(peg.model(), mjOBJ_BODY, "peg");
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(yaw(gripper.data()[i]->xquat + 4 * hand), M_PI / 2, 0.02);
    EXPECT_NEAR(yaw(gripper.data()[i]->xquat + 4 * mj_name2id(gripper.model(), mjOBJ_BODY, "peg")),
                0.0, 0.02);
    EXPECT_NEAR(yaw(peg.data()[i]->xquat + 4 * hand), 0.0, 0.02);
    EXPECT_NEAR(yaw(peg.data()[i]->xquat + 4 * peg_body), M_PI / 2, 0.02);
    // p[4:8] is the hand's quaternion.
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(peg.proprio()[8 * i + 4 + k], peg.data()[i]->xquat[4 * hand + k], 1e-5);
    }
  }
  // a[3] turns the hand: 10 agent steps at +1 = 20 env steps of 0.05 rad.
  std::vector<float> a(2 * 5, 0.f);
  for (int i = 0; i < 2; ++i) a[5 * i + 3] = 1.f;
  for (int t = 0; t < 10; ++t) peg.step(a.data());
  // Then let the hand catch up with the mocap through the weld.
  std::fill(a.begin(), a.end(), 0.f);
  for (int t = 0; t < 10; ++t) peg.step(a.data());
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(yaw(peg.data()[i]->xquat + 4 * hand), 1.0, 0.05);
}

// Rewards of every env step under the expert, with noise so the episodes also wander, and under
// random actions: "reward >= 9.9" holds exactly when the success test does, and then it is 10.
class TopBandTest : public ::testing::TestWithParam<std::string> {};

TEST_P(TopBandTest, SuccessIsTheRewardsTopBand) {
  constexpr int kEnvs = 6;
  Batch batch = make_batch(GetParam(), kEnvs, Split::Train, 1);
  const int a_dim = batch.action_dim();
  std::vector<float> a(static_cast<size_t>(kEnvs) * a_dim);
  Rng rng(3, 1);
  int successes = 0, checked = 0;
  for (int t = 0; t < 2 * batch.config().episode_steps; ++t) {
    batch.expert_actions(a.data());
    for (int i = 0; i < kEnvs; ++i) {
      // Envs 0-1 act at random, 2-3 follow the noisy expert, 4-5 the expert.
      const float noise = i < 2 ? 1e9f : (i < 4 ? 0.5f : 0.f);
      for (int k = 0; k < a_dim; ++k) {
        float& v = a[static_cast<size_t>(i) * a_dim + k];
        v = noise > 1e8f ? 2.f * rng.uniform() - 1.f : v + noise * (2.f * rng.uniform() - 1.f);
      }
    }
    batch.step(a.data());
    for (int i = 0; i < kEnvs; ++i) {
      if (batch.first()[i]) continue;
      const float r = batch.reward()[i];
      const bool s = batch.success()[i] != 0;
      if (r >= 9.9f) {
        EXPECT_TRUE(s) << "env " << i << " step " << t << " reward " << r;
      }
      if (s) {
        EXPECT_EQ(r, 10.f) << "env " << i << " step " << t;
      }
      successes += s;
      checked += 1;
    }
  }
  EXPECT_GT(successes, 0) << "the check saw no success at all";
  EXPECT_LT(successes, checked);
}

INSTANTIATE_TEST_SUITE_P(AllTasks, TopBandTest, ::testing::ValuesIn(meta_world_task_names()),
                         [](const auto& param_info) {
                           std::string s = param_info.param;
                           for (char& ch : s) ch = ch == '-' ? '_' : ch;
                           return s;
                         });

}  // namespace hands::envs
