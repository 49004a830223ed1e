// The robot every scene shares (arm.xml), measured against the authors' Sawyer as AUDIT-TASKS.md
// measured it: the fingertip offset, the gripper's dynamics and opening range, and what
// proprioception reports.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "envs/batch.hpp"
#include "envs/reward.hpp"

namespace hands::envs {

namespace {

// One env of `task`, one env step per agent step (so every step() is one env step).
BatchConfig one_env(const std::string& task) {
  BatchConfig c;
  c.task = task;
  c.num_envs = 1;
  c.seed = 5;
  c.action_repeat = 1;
  c.episode_steps = 400;
  return c;
}

// The opening after each of `steps` env steps with the gripper command held at `g` and the hand
// target still.
std::vector<double> openings(Batch& batch, float g, int steps) {
  std::vector<float> a(batch.action_dim(), 0.f);
  a.back() = g;
  std::vector<double> out;
  for (int t = 0; t < steps; ++t) {
    batch.step(a.data());
    out.push_back(batch.robot().opening(batch.data()[0]));
  }
  return out;
}

void print(const char* what, const std::vector<double>& v) {
  std::printf("%-22s", what);
  for (double x : v) std::printf(" %.3f", x);
  std::printf("\n");
}

}  // namespace

// Reference: tcp - hand = (0, 0, -0.045) at every reset (the old arm: (-0.02, 0, -0.02)).
TEST(Arm, ToolCentrePointIsCentredFourAndAHalfCentimetresBelowTheHand) {
  for (const std::string& task : meta_world_task_names()) {
    Batch batch(one_env(task));
    const mjData* d = batch.data()[0];
    const Vec3 hand = batch.robot().hand(d), tcp = batch.robot().tcp(d);
    // The rotated-gripper start turns the hand about z, which keeps a z offset a z offset.
    EXPECT_NEAR(tcp[0] - hand[0], 0.0, 0.001) << task;
    EXPECT_NEAR(tcp[1] - hand[1], 0.0, 0.001) << task;
    EXPECT_NEAR(tcp[2] - hand[2], -0.045, 0.001) << task;
  }
}

// Reference: the position channel is the hand body (the old project reported the tcp).
TEST(Arm, ProprioceptionReportsTheHandBody) {
  Batch batch(one_env("button-press"));
  std::vector<float> a = {0.7f, -0.4f, -0.5f, 1.f};
  for (int t = 0; t < 12; ++t) {
    batch.step(a.data());
    const Vec3 hand = batch.robot().hand(batch.data()[0]);
    for (int k = 0; k < 3; ++k) EXPECT_FLOAT_EQ(batch.proprio()[k], static_cast<float>(hand[k]));
    EXPECT_FLOAT_EQ(batch.proprio()[3], static_cast<float>(batch.robot().opening(batch.data()[0])));
  }
}

// Reference (sim): from open, a = +1 gives 0.999, 0.983, 0.958, ... 0.597 after 10 env steps and
// the closing stop (0.297) after ~15-20; the old servo was at 0.054 after 2 steps and closed to
// 0.001.
TEST(Arm, GripperClosesInFifteenToTwentyEnvStepsAndStopsAtThirtyPercent) {
  Batch batch(one_env("button-press"));
  const double open = batch.robot().opening(batch.data()[0]);
  EXPECT_NEAR(open, 1.0, 0.01) << "open = fingertip sites 10 cm apart";
  const std::vector<double> close = openings(batch, 1.f, 30);
  print("a=+1 from open:", close);
  EXPECT_GT(close[0], 0.97);
  EXPECT_GT(close[4], 0.80);
  EXPECT_GT(close[9], 0.50);
  EXPECT_LT(close[9], 0.70);
  int closed_at = -1;
  for (size_t t = 0; t < close.size(); ++t) {
    if (closed_at < 0 && close[t] <= 0.31) closed_at = static_cast<int>(t) + 1;
    EXPECT_GE(close[t], 0.28) << "the stop keeps the fingertips >= 2.8 cm apart, step " << t;
  }
  EXPECT_GE(closed_at, 13);
  EXPECT_LE(closed_at, 22);
  EXPECT_NEAR(close.back(), 0.30, 0.015);
  // The squeeze is a saturated force of hundreds of newtons (reference: 400 (1 - q)).
  const mjData* d = batch.data()[0];
  for (int f = 0; f < 2; ++f) {
    EXPECT_GT(d->actuator_force[batch.robot().finger_ctrl[f]], 300.0);
  }
}

// Reference: a = 0 barely moves resting fingers (it latches); any a >~ 0.2 drives them to the
// stop; a = -1 opens as slowly as +1 closes. (The old servo: a = 0 meant half open, 0.40.)
TEST(Arm, GripperLatchesAtZeroSaturatesForSmallCommandsAndReopens) {
  Batch batch(one_env("button-press"));
  const std::vector<double> hold_open = openings(batch, 0.f, 20);
  print("a=0 from open:", hold_open);
  EXPECT_GT(hold_open.back(), 0.97) << "a = 0 keeps an open gripper open";
  const std::vector<double> gentle = openings(batch, 0.25f, 40);
  print("a=0.25 from open:", gentle);
  EXPECT_LT(gentle.back(), 0.32) << "a small positive command still closes to the stop";
  const std::vector<double> hold_closed = openings(batch, 0.f, 20);
  print("a=0 from closed:", hold_closed);
  EXPECT_LT(hold_closed.back(), 0.38) << "a = 0 keeps a closed gripper (nearly) closed";
  const std::vector<double> reopen = openings(batch, -1.f, 30);
  print("a=-1 from closed:", reopen);
  EXPECT_LT(reopen[4], 0.6) << "opening is as slow as closing";
  EXPECT_GT(reopen.back(), 0.99);
}

}  // namespace hands::envs

namespace hands::envs {

namespace {

// Drives the commanded target (not the hand) to `target` at full speed and holds it there for
// 200 env steps in a reach-hard env (hand box z locked at 0.05), as the audit drove the reference
// mocap; returns where the hand ends.
Vec3 hand_reached_for(const Vec3& target) {
  BatchConfig c = one_env("reach-hard");
  Batch batch(c);
  Vec3 cmd = batch.task().info().hand_init;
  std::vector<float> a(4, 0.f);
  a[3] = -1.f;
  for (int t = 0; t < 300; ++t) {
    for (int k = 0; k < 2; ++k) {
      a[k] = static_cast<float>(std::clamp(100.0 * (target[k] - cmd[k]), -1.0, 1.0));
      cmd[k] += 0.01 * a[k];
    }
    batch.step(a.data());
  }
  return batch.robot().hand(batch.data()[0]);
}

}  // namespace

// The audit's table (reference hand positions reached, AUDIT-TASKS.md section 1):
//   (-0.3, 0.85) -> (-0.285, 0.807, 0.067-0.071)   (0, 0.85) -> (0, 0.835, 0.051)
//   (0.1, 0.85) -> (0.098, 0.832, 0.055)           (-0.5, 0.9) -> (-0.44..-0.47, 0.79-0.84, 0.07-0.10)
// The old arm reached every one of them within 1 mm.
TEST(Arm, FarSideOfTheTableIsOutOfReachAsForTheReferenceSawyer) {
  struct Row {
    Vec3 target, reference;
    double tol;
  };
  const Row rows[] = {{{-0.3, 0.85, 0.05}, {-0.285, 0.807, 0.069}, 0.015},
                      {{0.0, 0.85, 0.05}, {0.0, 0.835, 0.051}, 0.012},
                      {{0.1, 0.85, 0.05}, {0.098, 0.832, 0.055}, 0.012},
                      {{-0.5, 0.9, 0.05}, {-0.455, 0.815, 0.085}, 0.03}};
  for (const Row& row : rows) {
    const Vec3 hand = hand_reached_for(row.target);
    std::printf("target (%.2f, %.2f): hand (%.3f, %.3f, %.3f), reference (%.3f, %.3f, %.3f)\n",
                row.target[0], row.target[1], hand[0], hand[1], hand[2], row.reference[0],
                row.reference[1], row.reference[2]);
    EXPECT_LT(distance(hand, row.reference), row.tol) << row.target[0] << ", " << row.target[1];
  }
  // Short of (-0.3, 0.85) by ~4 cm in y; (0, 0.85) and (0.1, 0.85) within 2 cm.
  EXPECT_LT(hand_reached_for({-0.3, 0.85, 0.05})[1], 0.825);
  EXPECT_GT(hand_reached_for({0.0, 0.85, 0.05})[1], 0.83);
  // The near side is reached. (So is reach-hard's train goal (-0.2, 0.85) within the success
  // radius, by commanding past it: the expert tests check that.)
  for (const Vec3& t : {Vec3{-0.5, 0.3, 0.05}, Vec3{0.1, 0.3, 0.05}, Vec3{-0.2, 0.45, 0.05}}) {
    const Vec3 hand = hand_reached_for(t);
    std::printf("target (%.2f, %.2f): hand (%.3f, %.3f, %.3f)\n", t[0], t[1], hand[0], hand[1], hand[2]);
    EXPECT_LT(std::hypot(hand[0] - t[0], hand[1] - t[1]), 0.005) << t[0] << ", " << t[1];
  }
}

// reach-hard's straight-line expert on test goals: the reference misses (-0.4, 0.9) and (-0.5, 0.9)
// (min distances 0.064 and 0.093) and reaches the rest of both test segments. The old arm reached
// every test goal (min distance <= 0.021).
TEST(Arm, ReachHardFarLeftTestGoalsAreOutOfReach) {
  std::vector<Layout> layouts;
  for (int side = 0; side < 2; ++side) {
    for (int i = 0; i <= 12; ++i) {
      Layout l;
      l.flip = side;
      l.pos[0] = {-0.5 + 0.05 * i, side == 0 ? 0.9 : 0.3, 0.05};
      layouts.push_back(l);
    }
  }
  BatchConfig c;
  c.task = "reach-hard";
  c.num_envs = static_cast<int>(layouts.size());
  c.fixed_layouts = layouts;
  Batch batch(c);
  std::vector<float> a(layouts.size() * 4);
  std::vector<double> closest(layouts.size(), 1e9);
  for (int t = 0; t < batch.config().episode_steps; ++t) {
    batch.expert_actions(a.data());
    batch.step(a.data());
    for (size_t i = 0; i < layouts.size(); ++i) {
      closest[i] = std::min(closest[i], distance(batch.robot().tcp(batch.data()[i]), layouts[i].pos[0]));
    }
  }
  for (size_t i = 0; i < layouts.size(); ++i) {
    const Vec3& g = layouts[i].pos[0];
    std::printf("goal (%5.2f, %.2f): closest %.3f\n", g[0], g[1], closest[i]);
    const bool out_of_reach = g[1] > 0.5 && g[0] < -0.375;
    if (out_of_reach) {
      EXPECT_GT(closest[i], 0.06) << g[0] << ", " << g[1];
      EXPECT_FALSE(batch.episode_success()[i]);
    } else {
      EXPECT_TRUE(batch.episode_success()[i]) << g[0] << ", " << g[1];
    }
  }
  EXPECT_GT(closest[0], 0.08) << "(-0.5, 0.9): the reference misses it by 0.093";
}

// The boundary maps a commanded target and back (the batch stores only the mocap).
TEST(Arm, WorkspaceBoundaryIsInvertible) {
  const Workspace w;
  for (const Vec3& p : {Vec3{-0.5, 1.0, 0.05}, Vec3{0.3, 0.9, 0.3}, Vec3{0, 0.6, 0.2},
                        Vec3{-0.4, 0.95, 0.045}}) {
    const Vec3 r = w.reachable(p), back = w.commanded(r);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(back[k], p[k], 1e-12);
  }
  EXPECT_EQ(w.reachable({0, 0.6, 0.2}), (Vec3{0, 0.6, 0.2})) << "inside: unchanged";
}

}  // namespace hands::envs

namespace hands::envs {

namespace {

double yaw_of_x_axis(const mjtNum* xmat) { return std::atan2(xmat[3], xmat[0]); }
double wrap(double a) { return std::remainder(a, 2.0 * M_PI); }

}  // namespace

// The rotation variants' h is fixed to the hand (the authors' rotate_gripper branch) and turns
// with the gripper's yaw; every other task's h is the track camera, whose world orientation never
// changes. (The old h was the track camera everywhere.)
TEST(Arm, WristCameraTurnsWithTheGripperOnlyInTheRotationVariants) {
  for (const std::string& task : {std::string("peg-insert-side-rot-gripper"),
                                  std::string("peg-insert-side-rot-peg"),
                                  std::string("peg-insert-side"), std::string("button-press")}) {
    Batch batch(one_env(task));
    const mjModel* m = batch.model();
    mjData* d = batch.data()[0];
    const int h = mj_name2id(m, mjOBJ_CAMERA, "h");
    ASSERT_GE(h, 0);
    const bool turns = batch.action_dim() == 5;
    const int hand = batch.robot().hand_body;
    const double hand0 = std::atan2(d->xmat[9 * hand + 3], d->xmat[9 * hand]);
    const double cam0 = yaw_of_x_axis(d->cam_xmat + 9 * h);
    std::vector<double> mat0(d->cam_xmat + 9 * h, d->cam_xmat + 9 * h + 9);
    if (turns) {
      std::vector<float> a(5, 0.f);
      a[3] = 1.f;  // 0.05 rad of yaw per env step
      for (int t = 0; t < 16; ++t) batch.step(a.data());
      mj_forward(m, d);
    } else {
      // 4-D tasks have no yaw action: turn the mocap by hand.
      const double yaw = hand0 + 0.8;
      mjtNum* q = d->mocap_quat + 4 * batch.robot().mocap;
      q[0] = std::cos(0.5 * yaw);
      q[1] = q[2] = 0;
      q[3] = std::sin(0.5 * yaw);
      for (int s = 0; s < 400; ++s) mj_step(m, d);
      mj_forward(m, d);
    }
    const double hand_turn = wrap(std::atan2(d->xmat[9 * hand + 3], d->xmat[9 * hand]) - hand0);
    const double cam_turn = wrap(yaw_of_x_axis(d->cam_xmat + 9 * h) - cam0);
    std::printf("%s: hand turned %.3f rad, h turned %.3f rad\n", task.c_str(), hand_turn, cam_turn);
    EXPECT_GT(std::abs(hand_turn), 0.6) << task;
    if (turns) {
      EXPECT_EQ(m->cam_mode[h], mjCAMLIGHT_FIXED) << task;
      EXPECT_NEAR(m->cam_fovy[h], 115.0, 1e-9) << task;
      EXPECT_NEAR(cam_turn, hand_turn, 0.01) << task;
      // 5 cm behind and 5 cm above the hand origin in the hand's frame.
      const mjtNum* R = d->xmat + 9 * hand;
      const mjtNum* p = d->xpos + 3 * hand;
      const double local[3] = {-0.05, 0, 0.05};
      for (int k = 0; k < 3; ++k) {
        const double want = p[k] + R[3 * k] * local[0] + R[3 * k + 1] * local[1] + R[3 * k + 2] * local[2];
        EXPECT_NEAR(d->cam_xpos[3 * h + k], want, 1e-9) << task;
      }
    } else {
      EXPECT_EQ(m->cam_mode[h], mjCAMLIGHT_TRACK) << task;
      for (int k = 0; k < 9; ++k) EXPECT_NEAR(d->cam_xmat[9 * h + k], mat0[k], 1e-9) << task;
    }
  }
}

}  // namespace hands::envs

namespace hands::envs {

// reach-hard's reward is the fork's: tolerance(|tcp - goal|, (0, radius), margin = initial
// distance) in [0, 1], and 10 at success (the old one was 10 * tolerance, up to 9.5 unsuccessful).
// The radius is 0.0575, the fork's 0.06 at its lower resting hand (reach_hard.cpp).
TEST(ReachHard, RewardIsTheForksBareToleranceAndTenAtSuccess) {
  BatchConfig c = one_env("reach-hard");
  Layout l;
  l.flip = 0;
  l.pos[0] = {-0.2, 0.85, 0.05};
  c.fixed_layouts = {l};
  Batch batch(c);
  const mjData* d = batch.data()[0];
  const double margin = distance(batch.robot().tcp(d), l.pos[0]);
  std::vector<float> a(4, 0.f);
  a[3] = -1.f;
  bool saw_success = false;
  double max_unsuccessful = 0;
  for (int t = 0; t < 60; ++t) {
    batch.expert_actions(a.data());
    batch.step(a.data());
    const double dist = distance(batch.robot().tcp(d), l.pos[0]);
    const float r = batch.reward()[0];
    if (dist <= 0.0575) {
      EXPECT_EQ(r, 10.f) << "step " << t;
      saw_success = true;
    } else {
      EXPECT_NEAR(r, tolerance(dist, 0, 0.0575, margin), 1e-6) << "step " << t;
      EXPECT_LE(r, 1.f);
      max_unsuccessful = std::max(max_unsuccessful, static_cast<double>(r));
    }
  }
  EXPECT_TRUE(saw_success);
  EXPECT_GT(max_unsuccessful, 0.5) << "the shaping rises to ~1 at the success radius";
}

}  // namespace hands::envs

namespace hands::envs {

// What the expert test should demand of reach-hard's test split now that part of it is out of
// reach, as in the authors' setup: the expert reaches every goal the arm can reach (the near
// side, and the far side from x ~-0.36 on) and none of the far-left ones, so its rate is the
// reachable share of the split, ~89 % (0.5 * 0.14 / 0.6 of test layouts lie beyond x -0.36 on the
// far side). tests/envs/test_tasks.cpp keeps its generic >= 18/20 on 20 layouts (seed 11 passes).
TEST(ReachHard, ExpertReachesEveryReachableTestGoalAndNoFarLeftOne) {
  auto task = make_task("reach-hard");
  const std::vector<Layout> layouts = fixed_layouts(*task, Split::Test, 100);
  BatchConfig c;
  c.task = "reach-hard";
  c.num_envs = static_cast<int>(layouts.size());
  c.fixed_layouts = layouts;
  Batch batch(c);
  std::vector<float> a(layouts.size() * 4);
  for (int t = 0; t < batch.config().episode_steps; ++t) {
    batch.expert_actions(a.data());
    batch.step(a.data());
  }
  int successes = 0;
  for (size_t i = 0; i < layouts.size(); ++i) {
    const Vec3& g = layouts[i].pos[0];
    const bool ok = batch.episode_success()[i];
    successes += ok;
    if (g[1] < 0.5 || g[0] >= -0.33) {
      EXPECT_TRUE(ok) << g[0] << ", " << g[1];
    }
    if (g[1] > 0.5 && g[0] <= -0.39) {
      EXPECT_FALSE(ok) << g[0] << ", " << g[1];
    }
  }
  std::printf("reach-hard expert on 100 test layouts: %d succeeded\n", successes);
  EXPECT_GE(successes, 80);
  EXPECT_LE(successes, 96) << "the far-left goals must be out of reach";
}

}  // namespace hands::envs
