// The robot every scene shares (arm.xml), measured against the authors' Sawyer as AUDIT-TASKS.md
// measured it: the fingertip offset, the gripper's dynamics and opening range, and what
// proprioception reports.
#include <gtest/gtest.h>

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
  for (const std::string& task : task_names()) {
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
