#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "envs/batch.hpp"

namespace hands::envs {

namespace {

// Uniform random actions from a stream of their own, identical for any batch layout.
void random_actions(std::vector<float>& a, int n, int dim, int first_env, int step) {
  a.resize(static_cast<size_t>(n) * dim);
  for (int i = 0; i < n; ++i) {
    Rng rng(1000 + step, static_cast<uint64_t>(first_env + i));
    for (int k = 0; k < dim; ++k) a[static_cast<size_t>(i) * dim + k] = 2.f * rng.uniform() - 1.f;
  }
}

std::vector<double> state_of(const Batch& b, int i) {
  const mjData* d = b.data()[i];
  std::vector<double> s(d->qpos, d->qpos + b.model()->nq);
  s.insert(s.end(), d->qvel, d->qvel + b.model()->nv);
  s.insert(s.end(), d->mocap_pos, d->mocap_pos + 3 * b.model()->nmocap);
  return s;
}

BatchConfig small(int n, int first = 0) {
  BatchConfig c;
  c.num_envs = n;
  c.seed = 42;
  c.first_env = first;
  c.episode_steps = 30;  // short episodes so auto-reset is exercised
  return c;
}

}  // namespace

TEST(Batch, BatchEqualsEnvsSteppedAlone) {
  const int n = 4, steps = 70;
  const int64_t warnings_before = mujoco_warning_count();
  Batch batch(small(n));
  std::vector<std::unique_ptr<Batch>> alone;
  for (int i = 0; i < n; ++i) alone.push_back(std::make_unique<Batch>(small(1, i)));
  std::vector<float> a, a1;
  for (int t = 0; t < steps; ++t) {
    random_actions(a, n, batch.action_dim(), 0, t);
    batch.step(a.data());
    for (int i = 0; i < n; ++i) {
      random_actions(a1, 1, batch.action_dim(), i, t);
      alone[i]->step(a1.data());
      ASSERT_EQ(state_of(batch, i), state_of(*alone[i], 0)) << "env " << i << " step " << t;
      ASSERT_EQ(batch.reward()[i], alone[i]->reward()[0]);
      ASSERT_EQ(batch.first()[i], alone[i]->first()[0]);
      ASSERT_EQ(0, std::memcmp(batch.proprio() + 4 * i, alone[i]->proprio(), 4 * sizeof(float)));
    }
  }
  EXPECT_EQ(mujoco_warning_count(), warnings_before);
}

TEST(Batch, SameResultsForOneAndTwoThreads) {
  std::vector<std::vector<double>> states[2];
  for (int threads = 1; threads <= 2; ++threads) {
    ThreadLimit limit(threads);
    Batch batch(small(6));
    std::vector<float> a;
    for (int t = 0; t < 40; ++t) {
      random_actions(a, 6, batch.action_dim(), 0, t);
      batch.step(a.data());
    }
    for (int i = 0; i < 6; ++i) states[threads - 1].push_back(state_of(batch, i));
  }
  EXPECT_EQ(states[0], states[1]);
}

TEST(Batch, AutoResetAfterTimeLimit) {
  Batch batch(small(2));
  std::vector<float> a(2 * batch.action_dim(), 0.f);
  EXPECT_EQ(batch.first()[0], 1);
  for (int t = 1; t <= 30; ++t) {
    batch.step(a.data());
    EXPECT_EQ(batch.episode_step()[0], t);
    EXPECT_EQ(batch.done()[0], t == 30 ? 1 : 0);
    EXPECT_EQ(batch.first()[0], 0);
  }
  batch.step(a.data());
  EXPECT_EQ(batch.first()[0], 1);
  EXPECT_EQ(batch.done()[0], 0);
  EXPECT_EQ(batch.episode_step()[0], 0);
  EXPECT_EQ(batch.reward()[0], 0.f);
}

TEST(Batch, ResetHoldsHandAtInit) {
  Batch batch(small(3));
  const Vec3 init = batch.task().info().hand_init;
  for (int i = 0; i < 3; ++i) {
    const Vec3 hand = batch.robot().hand(batch.data()[i]);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(hand[k], init[k], 0.005) << "env " << i;
    EXPECT_GT(batch.proprio()[4 * i + 3], 0.9f) << "gripper starts open";
  }
}

TEST(Batch, NonFiniteActionNamesEnvAndComponent) {
  Batch batch(small(3));
  std::vector<float> a(3 * 4, 0.f);
  const auto before = state_of(batch, 0);
  a[2 * 4 + 1] = std::numeric_limits<float>::quiet_NaN();
  try {
    batch.step(a.data());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("env 2, component 1 is NaN"), std::string::npos) << e.what();
  }
  EXPECT_EQ(before, state_of(batch, 0)) << "no env moved";
  a[2 * 4 + 1] = std::numeric_limits<float>::infinity();
  EXPECT_THROW(batch.step(a.data()), Error);
}

TEST(Batch, OutOfRangeActionsAreClipped) {
  Batch a(small(1)), b(small(1));
  std::vector<float> big = {7.f, -3.f, 2.f, 9.f}, unit = {1.f, -1.f, 1.f, 1.f};
  for (int t = 0; t < 10; ++t) {
    a.step(big.data());
    b.step(unit.data());
  }
  EXPECT_EQ(state_of(a, 0), state_of(b, 0));
}

TEST(Batch, MocapStaysInHandBox) {
  BatchConfig c = small(1);
  c.episode_steps = 100;
  Batch batch(c);
  const TaskInfo& info = batch.task().info();
  std::vector<float> up = {1.f, 1.f, 1.f, 0.f};
  for (int t = 0; t < 60; ++t) batch.step(up.data());
  // The commanded target sits in the box corner; the mocap is where the arm reaches for it.
  const mjtNum* mocap = batch.data()[0]->mocap_pos + 3 * batch.robot().mocap;
  const Vec3 target = batch.workspace().commanded({mocap[0], mocap[1], mocap[2]});
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(target[k], info.hand_high[k], 1e-9);
}

TEST(Batch, InstabilityResetsOnlyThatEnv) {
  Batch batch(small(2));
  std::vector<float> a(2 * 4, 0.f);
  batch.step(a.data());
  mjData* d = batch.data()[1];
  for (int k = 0; k < batch.model()->nv; ++k) d->qvel[k] = 1e12;
  batch.step(a.data());
  EXPECT_EQ(batch.instabilities(), 1);
  EXPECT_EQ(batch.first()[1], 1);
  EXPECT_EQ(batch.first()[0], 0);
  EXPECT_EQ(batch.episode_step()[0], 2);
}

}  // namespace hands::envs

namespace hands::envs {

TEST(Batch, SaveAndLoadContinueBitForBit) {
  Batch a(small(3)), b(small(3));
  std::vector<float> act;
  for (int t = 0; t < 45; ++t) {
    random_actions(act, 3, 4, 0, t);
    a.step(act.data());
  }
  ByteWriter w;
  a.save(w);
  ByteReader r(w.bytes(), "batch");
  b.load(r);
  EXPECT_TRUE(r.done());
  for (int t = 45; t < 100; ++t) {
    random_actions(act, 3, 4, 0, t);
    a.step(act.data());
    b.step(act.data());
    for (int i = 0; i < 3; ++i) ASSERT_EQ(state_of(a, i), state_of(b, i)) << t;
    ASSERT_EQ(0, std::memcmp(a.proprio(), b.proprio(), 12 * sizeof(float)));
  }
  Batch other(small(2));
  ByteReader r2(w.bytes(), "batch");
  EXPECT_THROW(other.load(r2), Error);
}

}  // namespace hands::envs

namespace hands::envs {

namespace {

// A reach-hard env whose goal sits `dy` in +y of the tcp at reset (and 4.5 cm above it, the
// tcp-goal height difference of the locked plane), with a fixed layout.
BatchConfig goal_beside_tcp(double dy, int action_repeat) {
  BatchConfig probe;
  probe.task = "reach-hard";
  probe.num_envs = 1;
  Batch b(probe);
  const Vec3 tcp = b.robot().tcp(b.data()[0]);
  BatchConfig c = probe;
  Layout l;
  l.pos[0] = {tcp[0], tcp[1] + dy, tcp[2] + 0.045};
  c.fixed_layouts = {l};
  c.action_repeat = action_repeat;
  return c;
}

}  // namespace

// The authors' wrapper tests success on the last env step of each action repeat, and never at the
// reset observation (AUDIT-TASKS.md section 10). The old batch ORed both env steps and tested the
// reset state: a tcp that starts inside the success radius and leaves it during the first agent
// step counted as a success.
TEST(Batch, SuccessIsTestedOnTheLastEnvStepOfTheRepeatOnly) {
  const std::vector<float> away = {0.f, -1.f, 0.f, -1.f};
  // Find a goal offset where the tcp is inside the radius after env step 1 and outside after 2.
  double found = -1;
  for (double dy = 0.030; dy < 0.042 && found < 0; dy += 0.0005) {
    Batch one(goal_beside_tcp(dy, 1));
    one.step(away.data());
    const bool in1 = one.success()[0];
    one.step(away.data());
    if (in1 && !one.success()[0]) found = dy;
  }
  ASSERT_GT(found, 0) << "no offset puts the tcp inside after one env step and outside after two";
  Batch one(goal_beside_tcp(found, 1));
  EXPECT_EQ(one.success()[0], 0) << "the reset observation is not tested, though inside";
  EXPECT_EQ(one.episode_success()[0], 0);
  one.step(away.data());
  EXPECT_EQ(one.success()[0], 1);

  Batch two(goal_beside_tcp(found, 2));
  EXPECT_EQ(two.episode_success()[0], 0);
  two.step(away.data());
  EXPECT_EQ(two.success()[0], 0) << "inside after the first env step only";
  EXPECT_EQ(two.episode_success()[0], 0);
}

}  // namespace hands::envs
