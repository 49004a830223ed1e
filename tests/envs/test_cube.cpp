// The cube-grasping suite (envs/tasks/cube_grasp.cpp) against the facts of CUBE.md: control gain,
// gripper, initial boxes, proprioception, holding, reward, success, termination, the shifts and
// the scripted expert.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <set>
#include <vector>

#include "core/error.hpp"
#include "envs/batch.hpp"
#include "envs/reward.hpp"
#include "envs/tasks/cube_textures.hpp"

namespace hands::envs {

namespace {

BatchConfig cube_config(int n, const std::string& shift = "", int repeat = 2) {
  BatchConfig c;
  c.task = "cube-grasp";
  c.num_envs = n;
  c.seed = 7;
  c.shift = shift;
  c.action_repeat = repeat;
  c.episode_steps = 40 / repeat;
  return c;
}

int body(const Batch& b, const char* name) { return mj_name2id(b.model(), mjOBJ_BODY, name); }

Vec3 pos_of(const Batch& b, int env, const char* name) {
  const mjtNum* p = b.data()[env]->xpos + 3 * body(b, name);
  return {p[0], p[1], p[2]};
}

double width(const Batch& b, int env) {
  const mjModel* m = b.model();
  const mjData* d = b.data()[env];
  return d->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "r_close")]] +
         d->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "l_close")]];
}

// Runs the expert for one episode per env; returns the agent step of the first success (-1: none).
std::vector<int> expert_episodes(Batch& b) {
  std::vector<float> a(static_cast<size_t>(b.size()) * 4);
  std::vector<int> first(b.size(), -1);
  std::vector<uint8_t> over(b.size(), 0);
  for (int t = 1; t <= b.config().episode_steps; ++t) {
    b.expert_actions(a.data());
    b.step(a.data());
    for (int i = 0; i < b.size(); ++i) {
      if (over[i]) continue;
      if (first[i] < 0 && b.success()[i]) first[i] = t;
      over[i] = b.done()[i];
    }
  }
  return first;
}

int successes(const std::vector<int>& first) {
  int n = 0;
  for (int f : first) n += f > 0;
  return n;
}

// Mean one-step displacement of the grasp point in steady motion over n starts of the train
// distribution (the authors' protocol, CUBE.md section 11: 15 random starts, one env step each),
// at action `a` on every env. Our weld lags on the first step from rest (it moves ~17 % less), so
// each env starts one step earlier, at start - (its first step), and the step measured is its
// second, which begins where the authors' first did.
Vec3 mean_step(double drift, const std::array<float, 4>& a, int n = 15) {
  BatchConfig c = cube_config(n, "", 1);
  c.drift = drift;
  c.fixed_layouts = fixed_layouts(*make_task("cube-grasp"), Split::Train, n);
  std::vector<float> act(static_cast<size_t>(n) * 4);
  for (int i = 0; i < n; ++i) std::copy(a.begin(), a.end(), act.begin() + 4 * i);
  auto step_from = [&](const std::vector<Layout>& layouts, int warm) {
    BatchConfig cc = c;
    cc.fixed_layouts = layouts;
    Batch b(cc);
    for (int s = 0; s < warm; ++s) b.step(act.data());
    std::vector<Vec3> start(n), out(n);
    for (int i = 0; i < n; ++i) start[i] = b.robot().hand(b.data()[i]);
    b.step(act.data());
    for (int i = 0; i < n; ++i) {
      const Vec3 end = b.robot().hand(b.data()[i]);
      for (int k = 0; k < 3; ++k) out[i][k] = end[k] - start[i][k];
    }
    return out;
  };
  const std::vector<Vec3> first = step_from(c.fixed_layouts, 0);
  std::vector<Layout> earlier = c.fixed_layouts;
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) earlier[i].pos[4][k] -= first[i][k];
  }
  const std::vector<Vec3> second = step_from(earlier, 1);
  Vec3 mean{0, 0, 0};
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) mean[k] += second[i][k] / n;
  }
  return mean;
}

// The grasp point after `steps` idle env steps from the authors' fixed EE init (0, -0.1, 0.2).
Vec3 idle_from_fixed_init(double drift, int steps) {
  BatchConfig c = cube_config(1, "", 1);
  c.drift = drift;
  c.episode_steps = steps + 1;
  Layout l;
  l.pos[0] = {0.0, -0.3, 0.05};
  l.pos[4] = {0.0, -0.1, 0.2};
  c.fixed_layouts = {l};
  Batch b(c);
  std::vector<float> zero(4, 0.f);
  for (int s = 0; s < steps; ++s) b.step(zero.data());
  return b.robot().hand(b.data()[0]);
}

}  // namespace

// CUBE.md sections 1 and 11: the authors' env moves the grasp point 0.049 m per unit action per
// env step on every axis (half the nominal 0.1). With drift=0 (a clean arm) that is all, and an
// idle arm holds still.
TEST(Cube, ActionGainIs49MillimetresPerUnitAndTheCleanArmDoesNotDrift) {
  const int n = 15;
  for (int axis = 0; axis < 3; ++axis) {
    for (float sign : {1.f, -1.f}) {
      BatchConfig c = cube_config(n, "", 1);
      c.drift = 0;
      Batch b(c);
      std::vector<float> a(n * 4, 0.f);
      for (int i = 0; i < n; ++i) a[i * 4 + axis] = 0.5f * sign;  // half speed: stays in reach
      b.step(a.data());  // the first step from rest includes the weld's lag
      std::vector<Vec3> start(n);
      for (int i = 0; i < n; ++i) start[i] = b.robot().hand(b.data()[i]);
      for (int s = 0; s < 2; ++s) b.step(a.data());
      for (int i = 0; i < n; ++i) {
        const Vec3 end = b.robot().hand(b.data()[i]);
        for (int k = 0; k < 3; ++k) {
          const double per_step = (end[k] - start[i][k]) / 2;
          const double want = k == axis ? 0.5 * 0.049 * sign : 0.0;
          EXPECT_NEAR(per_step, want, 0.001) << "axis " << axis << " sign " << sign << " env " << i << " k " << k;
        }
      }
    }
  }
  BatchConfig c = cube_config(n, "", 1);
  c.drift = 0;
  Batch b(c);
  std::vector<float> zero(n * 4, 0.f);
  std::vector<Vec3> start(n);
  for (int i = 0; i < n; ++i) start[i] = b.robot().hand(b.data()[i]);
  for (int s = 0; s < 10; ++s) b.step(zero.data());
  for (int i = 0; i < n; ++i) {
    EXPECT_LT(distance(b.robot().hand(b.data()[i]), start[i]), 0.001) << "idle drift, env " << i;
  }
  EXPECT_LT(distance(idle_from_fixed_init(0, 40), {0.0, -0.1, 0.2}), 0.003);
}

// The default (drift=1) is the authors' env (CUBE.md sections 1, 10 item 1 and 11): 40 idle steps
// from (0, -0.1, 0.2) end at their (0.003, -0.248, 0.473); one step moves (0, -0.012, +0.014) at
// a = 0, -0.035 down at a[2] = -1 and +0.063 up at +1 (theirs -0.033 / +0.063 from 15 random
// starts), so the arm is slower down than up and an idle or random policy rises off the table.
TEST(Cube, DefaultDriftIsTheAuthorsMeasuredDrift) {
  const Vec3 end = idle_from_fixed_init(1, 40);
  EXPECT_LT(distance(end, {0.003, -0.248, 0.473}), 0.01) << end[0] << " " << end[1] << " " << end[2];
  const Vec3 idle = mean_step(1, {0, 0, 0, 0});
  EXPECT_NEAR(idle[0], 0.0, 0.003);
  EXPECT_NEAR(idle[1], -0.012, 0.003);
  EXPECT_NEAR(idle[2], 0.014, 0.003);
  const Vec3 down = mean_step(1, {0, 0, -1, 0}), up = mean_step(1, {0, 0, 1, 0});
  EXPECT_NEAR(down[2], -0.035, 0.003);
  EXPECT_NEAR(up[2], 0.063, 0.003);
  // Sideways: the gain plus the drift (theirs +y (0, +0.036, +0.015), -x (-0.049, -0.013, +0.015)).
  const Vec3 plus_y = mean_step(1, {0, 1, 0, 0}), minus_x = mean_step(1, {-1, 0, 0, 0});
  EXPECT_NEAR(plus_y[1], 0.036, 0.004);
  EXPECT_NEAR(minus_x[0], -0.049, 0.003);
  EXPECT_NEAR(minus_x[2], 0.015, 0.004);
  // Without drift the same steps are the bare gain.
  const Vec3 clean_up = mean_step(0, {0, 0, 1, 0});
  EXPECT_NEAR(clean_up[2], 0.049, 0.002);
  EXPECT_NEAR(clean_up[1], 0.0, 0.001);
}

// Section 1: width += 0.05 a[3] per env step, from 0.08 open: -1 gives 0.03, then 0 (the stop).
TEST(Cube, GripperWidthMovesFiveCentimetresPerUnitAction) {
  Batch b(cube_config(4, "", 1));
  std::vector<float> a(4 * 4, 0.f);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(width(b, i), 0.08, 1e-3);
  for (int i = 0; i < 4; ++i) a[i * 4 + 3] = -1;
  b.step(a.data());
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(width(b, i), 0.03, 2e-3) << i;
  b.step(a.data());
  for (int i = 0; i < 4; ++i) EXPECT_LT(width(b, i), 2e-3) << i;
  for (int i = 0; i < 4; ++i) a[i * 4 + 3] = 1;
  b.step(a.data());
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(width(b, i), 0.05, 2e-3) << i;
}

// Sections 1 and 2: the start boxes, the cube at rest on the table, proprio = EE - base, width in
// [-1, 1], finger contacts; the contact flags are fresh at reset, also after a successful episode
// (the authors' first obs then reports the last episode's stale contacts).
TEST(Cube, ResetStartsInTheBoxesWithFreshProprioception) {
  const int n = 12;
  Batch b(cube_config(n));
  auto check_reset = [&](int i) {
    const Layout& l = b.layout(i);
    const Vec3 ee = b.robot().hand(b.data()[i]), cube = pos_of(b, i, "cube");
    EXPECT_LT(distance(ee, l.pos[4]), 0.002) << i;
    EXPECT_GE(l.pos[4][0], -0.1); EXPECT_LE(l.pos[4][0], 0.1);
    EXPECT_GE(l.pos[4][1], -0.2); EXPECT_LE(l.pos[4][1], 0.0);
    EXPECT_GE(l.pos[4][2], 0.15); EXPECT_LE(l.pos[4][2], 0.25);
    EXPECT_GE(cube[0], -0.1 - 1e-3); EXPECT_LE(cube[0], 0.1 + 1e-3);
    EXPECT_GE(cube[1], -0.4 - 1e-3); EXPECT_LE(cube[1], -0.2 + 1e-3);
    EXPECT_NEAR(cube[2], 0.05, 1e-3) << "cube resting on the table top at 0.025";
    const float* p = b.proprio() + 6 * i;
    EXPECT_NEAR(p[0], ee[0], 1e-5);
    EXPECT_NEAR(p[1], ee[1] - 0.3, 1e-5);
    EXPECT_NEAR(p[2], ee[2], 1e-5);
    EXPECT_NEAR(p[3], 1.0, 1e-3) << "fully open";
    EXPECT_EQ(p[4], -1.f);
    EXPECT_EQ(p[5], -1.f);
  };
  for (int i = 0; i < n; ++i) check_reset(i);
  // The expert grasps and lifts; while it holds both flags are +1; the next episode starts fresh.
  std::vector<float> a(n * 4);
  std::vector<uint8_t> held(n, 0), checked(n, 0);
  for (int t = 0; t < 25; ++t) {
    b.expert_actions(a.data());
    b.step(a.data());
    for (int i = 0; i < n; ++i) {
      if (b.success()[i]) {
        EXPECT_EQ(b.proprio()[6 * i + 4], 1.f);
        EXPECT_EQ(b.proprio()[6 * i + 5], 1.f);
        held[i] = 1;
      }
      if (b.first()[i] && held[i] && !checked[i]) {
        check_reset(i);
        checked[i] = 1;
      }
    }
  }
  for (int i = 0; i < n; ++i) EXPECT_TRUE(checked[i]) << "env " << i << " never succeeded and reset";
}

// Section 5 on states built by hand: the hand brought to the cube, the fingers closed by the
// finger servos, the grip command and the cube's height set directly.
TEST(Cube, RewardAndSuccessOnHandBuiltStates) {
  Batch b(cube_config(1, "", 1));
  const Task& task = b.task();
  const mjModel* m = b.model();
  mjData* d = b.data()[0];
  const Robot& robot = b.robot();
  EpisodeMemo memo;
  task.begin_episode(m, d, robot, memo);

  // At reset: not holding; r = -|ee - cube| - 0.5.
  const Vec3 cube0 = pos_of(b, 0, "cube");
  EXPECT_NEAR(task.step_reward(m, d, robot, memo), -distance(robot.hand(d), cube0) - 0.5, 1e-5);
  EXPECT_FALSE(task.success(m, d, robot));

  // Bring the grasp point to the cube's centre, then close the fingers on it.
  auto settle = [&](const Vec3& target, double finger, int steps) {
    for (int k = 0; k < 3; ++k) d->mocap_pos[3 * robot.mocap + k] = target[k];
    d->ctrl[robot.finger_ctrl[0]] = finger;
    d->ctrl[robot.finger_ctrl[1]] = finger;
    for (int s = 0; s < steps; ++s) mj_step(m, d);
    mj_forward(m, d);
  };
  settle({cube0[0], cube0[1], cube0[2] + 0.1}, 0.04, 100);
  settle(cube0, 0.04, 100);
  settle(cube0, 0.015, 60);  // squeeze: each finger 1 cm inside the cube's face
  d->userdata[0] = -1;        // the last grip command closed
  const double w = width(b, 0);
  EXPECT_GT(w, 0.045);
  EXPECT_LT(w, 0.05);
  memo.v[0] = 0;
  const Vec3 ee = robot.hand(d), cube = pos_of(b, 0, "cube");
  const double z = (cube[2] - 0.05) / 0.25;
  EXPECT_NEAR(task.step_reward(m, d, robot, memo), -distance(ee, cube) + 10 - 0.5 + 100 * z, 1e-4);
  EXPECT_NEAR(memo.v[0], z, 1e-12) << "z_scaled_old follows while holding";
  EXPECT_FALSE(task.success(m, d, robot));

  // The lift: 0.26 m up in 1.3 s (a jump of the target would shake the cube out), still squeezing.
  for (int s = 1; s <= 130; ++s) settle({cube0[0], cube0[1], cube0[2] + 0.002 * s}, 0.015, 2);
  settle({cube0[0], cube0[1], cube0[2] + 0.26}, 0.015, 40);
  const Vec3 lifted = pos_of(b, 0, "cube");
  ASSERT_GT(lifted[2], 0.30) << "the cube came up with the hand";
  const double z1 = (lifted[2] - 0.05) / 0.25;
  EXPECT_TRUE(task.success(m, d, robot));
  const double before = memo.v[0];
  EXPECT_NEAR(task.step_reward(m, d, robot, memo),
              -distance(robot.hand(d), lifted) + 10 - 0.5 + 100 * (z1 - before) + 1000, 1e-3);

  // Holding needs a[3] < 0 (CUBE.md bug 4): an opening command loses holding, success and the
  // lift term, although the cube is still between the fingers.
  d->userdata[0] = 0.5;
  EpisodeMemo copy = memo;
  EXPECT_FALSE(task.success(m, d, robot));
  EXPECT_NEAR(task.step_reward(m, d, robot, copy), -distance(robot.hand(d), lifted) - 0.5, 1e-4);
  EXPECT_EQ(copy.v[0], memo.v[0]) << "z_scaled_old only moves while holding";

  // Holding needs width > 0.015: fingers closed on nothing are not holding.
  d->userdata[0] = -1;
  settle({0.3, -0.1, 0.3}, 0.0, 200);
  EXPECT_LT(width(b, 0), 0.015);
  EXPECT_FALSE(task.success(m, d, robot));
}

// Section 5: the episode ends at the success step (terminal) or after 40 env steps (not terminal).
TEST(Cube, EpisodeEndsAtSuccessOrAtTheTimeLimit) {
  const int n = 6;
  Batch b(cube_config(n));
  EXPECT_EQ(b.config().episode_steps, 20);
  std::vector<float> a(n * 4);
  std::vector<uint8_t> ended(n, 0);
  for (int t = 1; t <= 20; ++t) {
    b.expert_actions(a.data());
    b.step(a.data());
    for (int i = 0; i < n; ++i) {
      if (ended[i]) continue;
      EXPECT_EQ(b.done()[i], b.success()[i]) << "env " << i << " step " << t;
      if (b.done()[i]) {
        EXPECT_EQ(b.terminal()[i], 1);
        EXPECT_GT(b.reward()[i], 1000.f);
        EXPECT_LT(t, 20);
        ended[i] = 1;
      }
    }
  }
  for (int i = 0; i < n; ++i) EXPECT_TRUE(ended[i]) << i;

  // An idle arm without drift (drift=0) sits still, so both env steps of an agent step score the
  // same and the agent step's reward is 1.99 times one of them.
  BatchConfig still = cube_config(n);
  still.drift = 0;
  Batch idle(still);
  std::vector<float> zero(n * 4, 0.f);
  for (int t = 1; t <= 20; ++t) {
    idle.step(zero.data());
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(idle.done()[i], t == 20 ? 1 : 0);
      EXPECT_EQ(idle.terminal()[i], 0);
      EXPECT_NEAR(idle.reward()[i], 1.99 * (-distance(idle.robot().hand(idle.data()[i]), pos_of(idle, i, "cube")) - 0.5),
                  1e-3) << "r1 + 0.99 r2 of an idle step";
    }
  }
  idle.step(zero.data());
  for (int i = 0; i < n; ++i) EXPECT_EQ(idle.first()[i], 1);
}

// The authors' expert drives their env one env step at a time (DAgger labels, DAC demos): at
// action repeat 1 it succeeds on >= 98 of 100 train layouts; at repeat 2 too on train.
TEST(Cube, ExpertSucceedsOnOneHundredFixedTrainLayouts) {
  for (int repeat : {1, 2}) {
    BatchConfig c = cube_config(100, "", repeat);
    c.fixed_layouts = fixed_layouts(*make_task("cube-grasp"), Split::Train, 100);
    Batch b(c);
    const std::vector<int> first = expert_episodes(b);
    EXPECT_GE(successes(first), 98) << "action repeat " << repeat;
    EXPECT_EQ(b.instabilities(), 0);
  }
}

// Every test distribution and the variants' train distributions at action repeat 1 (25 layouts
// each here; `hands expert task=cube-grasp shift=all episodes=100` gives the README's rates).
TEST(Cube, ExpertSucceedsOnEveryShift) {
  const auto task = make_task("cube-grasp");
  for (const std::string& shift : task->shifts()) {
    if (shift == "height" || shift == "distractors" || shift == "textures") continue;
    BatchConfig c = cube_config(25, shift, 1);
    Batch b(c);
    const std::vector<int> first = expert_episodes(b);
    EXPECT_GE(successes(first), 24) << shift;
  }
}

// Section 2: the height shift moves the table, the cube and the lift goal, not the robot, the EE
// start box or the third-person camera.
TEST(Cube, HeightShiftMovesTableCubeAndGoalOnly) {
  for (double z : {-0.10, -0.05, 0.05, 0.10}) {
    char name[32];
    std::snprintf(name, sizeof(name), "height%+.2f", z);
    Batch b(cube_config(8, name));
    const mjModel* m = b.model();
    const int top = mj_name2id(m, mjOBJ_GEOM, "table_top"), cam = mj_name2id(m, mjOBJ_CAMERA, "3");
    for (int i = 0; i < b.size(); ++i) {
      const mjData* d = b.data()[i];
      EXPECT_NEAR(d->geom_xpos[3 * top + 2] + 0.025, 0.025 + z, 1e-9) << name;
      EXPECT_NEAR(pos_of(b, i, "cube")[2], 0.05 + z, 1e-3) << name;
      EXPECT_NEAR(pos_of(b, i, "base")[2], 0.0, 1e-12);
      EXPECT_NEAR(d->cam_xpos[3 * cam + 2], 0.4473, 1e-9);
      const Vec3& s = b.layout(i).pos[4];
      EXPECT_TRUE(s[2] >= 0.15 && s[2] <= 0.25) << "EE start box is not shifted";
    }
    // The lift goal: success first holds with the cube's centre 0.25 above its shifted start
    // (the expert at action repeat 1, as the authors drive it).
    BatchConfig one = cube_config(8, name, 1);
    Batch b1(one);
    std::vector<float> a(8 * 4);
    std::vector<uint8_t> over(8, 0);
    int seen = 0;
    for (int t = 0; t < 40; ++t) {
      b1.expert_actions(a.data());
      b1.step(a.data());
      for (int i = 0; i < 8; ++i) {
        if (over[i] || !b1.success()[i]) continue;
        over[i] = 1;
        ++seen;
        const double cz = pos_of(b1, i, "cube")[2];
        EXPECT_GE(cz, 0.30 + z - 1e-9) << name;
        EXPECT_LT(cz, 0.30 + z + 0.1) << name;
      }
    }
    EXPECT_GE(seen, 7) << name;
  }
}

// Section 2: three distractors that never touch each other or the target, colours by set; none in
// the base task (parked off the table).
TEST(Cube, DistractorsAreApartInTheirBoxAndColouredBySet) {
  const auto task = make_task("cube-grasp");
  const std::vector<std::pair<std::string, std::array<int, 3>>> sets = {
      {"distractors-mix", {0, 1, 2}}, {"distractors-red", {0, 0, 0}}, {"distractors-green", {1, 1, 1}},
      {"distractors-blue", {2, 2, 2}}, {"distractors-brown", {3, 3, 3}}, {"distractors-white", {4, 4, 4}},
      {"distractors-black", {5, 5, 5}}};
  for (const auto& [name, colours] : sets) {
    Rng rng(3, 9);
    for (int r = 0; r < 200; ++r) {
      const Layout l = task->sample_layout(rng, Split::Test, name);
      EXPECT_EQ(l.distractor_colour, colours) << name;
      for (int a = 0; a < 4; ++a) {
        for (int c = a + 1; c < 4; ++c) {
          const bool apart = std::abs(l.pos[a][0] - l.pos[c][0]) >= 0.05 || std::abs(l.pos[a][1] - l.pos[c][1]) >= 0.05;
          EXPECT_TRUE(apart) << name << " " << a << " " << c;
        }
      }
      for (int k = 1; k <= 3; ++k) {
        EXPECT_TRUE(l.pos[k][0] >= -0.25 && l.pos[k][0] <= 0.25 && l.pos[k][1] >= -0.55 && l.pos[k][1] <= -0.05);
        EXPECT_EQ(l.pos[k][2], 0.05);
      }
    }
  }
  Rng rng(3, 9);
  const Layout base = task->sample_layout(rng, Split::Train, "");
  EXPECT_EQ(base.distractor_colour, (std::array<int, 3>{-1, -1, -1}));
  // In a batch the distractors rest where the layout put them, dynamic and on the table.
  Batch b(cube_config(4, "distractors-mix"));
  for (int i = 0; i < 4; ++i) {
    for (int k = 0; k < 3; ++k) {
      const std::string n = "distractor" + std::to_string(k);
      EXPECT_LT(distance(pos_of(b, i, n.c_str()), b.layout(i).pos[1 + k]), 0.003);
    }
  }
}

// Section 4: 5 train and 20 held-out textures, one drawn per reset; all 26 (with the default
// wood) differ.
TEST(Cube, TableTexturesAreDrawnFromTheirSplitAndAllDiffer) {
  const auto task = make_task("cube-grasp");
  std::set<int> train, test;
  Rng rng(5, 5);
  for (int r = 0; r < 500; ++r) {
    train.insert(task->sample_layout(rng, Split::Train, "textures-train").texture);
    test.insert(task->sample_layout(rng, Split::Test, "textures-test").texture);
  }
  EXPECT_EQ(train, (std::set<int>{1, 2, 3, 4, 5}));
  EXPECT_EQ(test.size(), 20u);
  EXPECT_EQ(*test.begin(), 6);
  EXPECT_EQ(*test.rbegin(), 25);
  EXPECT_EQ(task->sample_layout(rng, Split::Train, "height-0.05").texture, 0);
  Batch b(cube_config(1));
  const mjModel* m = b.model();
  std::set<uint64_t> distinct;  // FNV-1a of each texture's pixels
  for (int k = 0; k <= kNumTableTextures; ++k) {
    const int id = mj_name2id(m, mjOBJ_TEXTURE, ("table_tex" + std::to_string(k)).c_str());
    ASSERT_GE(id, 0);
    const uint8_t* p = m->tex_rgb + m->tex_adr[id];
    uint64_t h = 1469598103934665603ull;
    for (int i = 0; i < 3 * m->tex_width[id] * m->tex_height[id]; ++i) h = (h ^ p[i]) * 1099511628211ull;
    distinct.insert(h);
  }
  EXPECT_EQ(distinct.size(), 26u);
}

TEST(Cube, UnknownShiftsAndUnnamedTestLayoutsAreRefused) {
  EXPECT_THROW(Batch(cube_config(1, "height-0.20")), ArgError);
  BatchConfig c = cube_config(1, "height");
  c.split = Split::Test;  // a family's tests are several distributions: name one
  EXPECT_THROW(Batch{c}, ArgError);
  BatchConfig mw;
  mw.num_envs = 1;
  mw.shift = "height-0.10";
  EXPECT_THROW(Batch{mw}, ArgError);
  // drift scales the cube suite's drift: in [0, 4], and only for its end-effector control.
  BatchConfig undrifted;
  undrifted.num_envs = 1;
  undrifted.drift = 0;
  EXPECT_THROW(Batch{undrifted}, ArgError);
  BatchConfig negative = cube_config(1);
  negative.drift = -0.5;
  EXPECT_THROW(Batch{negative}, ArgError);
  const auto task = make_task("cube-grasp");
  const auto d = task->eval_distributions("distractors");
  ASSERT_EQ(d.size(), 8u);
  EXPECT_EQ(d.front().name, "distractors-mix");
  EXPECT_EQ(d.back().name, "distractors-mix");
  EXPECT_EQ(task->eval_distributions("").size(), 5u);
  EXPECT_EQ(task->eval_distributions("textures-test").size(), 2u);
}

TEST(Cube, SameSeedGivesTheSameEpisodesWithOneOrTwoThreads) {
  auto run = [](int threads) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
    Batch b(cube_config(6, "distractors-mix"));
    std::vector<float> a(6 * 4);
    std::vector<double> out;
    for (int t = 0; t < 25; ++t) {
      for (int i = 0; i < 6; ++i) {
        Rng rng(100 + t, i);
        for (int k = 0; k < 4; ++k) a[i * 4 + k] = 2.f * rng.uniform() - 1.f;
      }
      if (t % 3 == 0) b.expert_actions(a.data());
      b.step(a.data());
      for (int i = 0; i < 6; ++i) {
        const mjData* d = b.data()[i];
        out.insert(out.end(), d->qpos, d->qpos + b.model()->nq);
        out.push_back(b.reward()[i]);
      }
    }
    return out;
  };
  EXPECT_EQ(run(1), run(2));
}

}  // namespace hands::envs

namespace hands::envs {

namespace {
bool same_layout(const Layout& a, const Layout& b) {
  return a.pos == b.pos && a.flip == b.flip && a.texture == b.texture && a.z_shift == b.z_shift &&
         a.distractor_colour == b.distractor_colour;
}
}  // namespace

// CUBE.md section 6: the authors draw new episodes at every evaluation. Ours come from a stream
// keyed by (run seed, evaluation index, episode): the same call gives the same layouts, another
// evaluation or seed new ones; the distributions of one evaluation share their cube and EE
// starts; the table textures cycle, so every held-out texture is seen. Meta-World keeps its 20
// fixed test layouts.
TEST(Cube, EvaluationLayoutsAreFreshPerEvaluationAndDeterministic) {
  const auto task = make_task("cube-grasp");
  ASSERT_TRUE(task->fresh_eval());
  const auto l0 = eval_layouts(*task, Split::Test, 20, "height-0.10", 3, 0);
  const auto again = eval_layouts(*task, Split::Test, 20, "height-0.10", 3, 0);
  const auto l1 = eval_layouts(*task, Split::Test, 20, "height-0.10", 3, 1);
  const auto other_seed = eval_layouts(*task, Split::Test, 20, "height-0.10", 4, 0);
  ASSERT_EQ(l0.size(), 20u);
  for (int i = 0; i < 20; ++i) {
    EXPECT_TRUE(same_layout(l0[i], again[i])) << i;
    EXPECT_NE(l0[i].pos[0], l1[i].pos[0]) << "evaluation 1 draws new cubes, episode " << i;
    EXPECT_NE(l0[i].pos[0], other_seed[i].pos[0]) << "another seed draws new cubes, episode " << i;
    EXPECT_NEAR(l0[i].pos[0][2], 0.05 - 0.10, 1e-12);
  }
  // Paired across the distributions of one evaluation: the same cube xy and EE start.
  const auto tex = eval_layouts(*task, Split::Test, 20, "textures-test", 3, 0);
  const auto red = eval_layouts(*task, Split::Test, 20, "distractors-red", 3, 0);
  for (int i = 0; i < 20; ++i) {
    EXPECT_EQ(tex[i].pos[4], l0[i].pos[4]);
    EXPECT_EQ(red[i].pos[4], l0[i].pos[4]);
    EXPECT_EQ(tex[i].pos[0][0], l0[i].pos[0][0]);
    EXPECT_EQ(tex[i].pos[0][1], l0[i].pos[0][1]);
  }
  // 20 episodes see the 20 held-out textures once each; 10 episodes see them over 2 evaluations.
  std::set<int> seen;
  for (const Layout& l : tex) seen.insert(l.texture);
  EXPECT_EQ(seen.size(), 20u);
  EXPECT_EQ(*seen.begin(), 6);
  EXPECT_EQ(*seen.rbegin(), 25);
  std::set<int> first, both;
  for (int e = 0; e < 2; ++e) {
    for (const Layout& l : eval_layouts(*task, Split::Test, 10, "textures-test", 3, e)) {
      (e == 0 ? first : both).insert(l.texture);
      both.insert(l.texture);
    }
  }
  EXPECT_EQ(first.size(), 10u);
  EXPECT_EQ(both.size(), 20u);
  std::set<int> train_tex;
  for (const Layout& l : eval_layouts(*task, Split::Train, 5, "textures-train", 3, 7)) train_tex.insert(l.texture);
  EXPECT_EQ(train_tex, (std::set<int>{1, 2, 3, 4, 5}));
  // Meta-World's evaluation layouts are its fixed ones, whatever the evaluation.
  const auto mw = make_task("button-press");
  EXPECT_FALSE(mw->fresh_eval());
  const auto fixed = fixed_layouts(*mw, Split::Test, 20);
  const auto mw5 = eval_layouts(*mw, Split::Test, 20, "", 3, 5);
  for (int i = 0; i < 20; ++i) EXPECT_TRUE(same_layout(fixed[i], mw5[i])) << i;
  // A batch given new layouts resets to them.
  BatchConfig c = cube_config(4, "height-0.10");
  c.split = Split::Test;
  c.fixed_layouts = std::vector<Layout>(l0.begin(), l0.begin() + 4);
  Batch b(c);
  b.set_fixed_layouts(std::vector<Layout>(l1.begin(), l1.begin() + 4));
  b.reset_all();
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(same_layout(b.layout(i), l1[i])) << i;
  EXPECT_THROW(b.set_fixed_layouts(std::vector<Layout>(l1.begin(), l1.begin() + 3)), ArgError);
}

// Out of distribution means out of distribution: the distractor family evaluates its training
// set (distractors-mix) again as the authors' DrQ did, but marks it in-distribution, so it is left
// out of test_success and of Table 1's pool.
TEST(Cube, TheMixedDistractorSetIsEvaluatedButNotOutOfDistribution) {
  const auto task = make_task("cube-grasp");
  const auto d = task->eval_distributions("distractors");
  ASSERT_EQ(d.size(), 8u);
  EXPECT_FALSE(d.front().ood);
  for (size_t k = 1; k + 1 < d.size(); ++k) EXPECT_TRUE(d[k].ood) << d[k].name;
  EXPECT_EQ(d.back().name, "distractors-mix");
  EXPECT_EQ(d.back().split, Split::Test);
  EXPECT_FALSE(d.back().ood);
  for (const char* f : {"", "height", "textures"}) {
    const auto e = task->eval_distributions(f);
    for (size_t k = 1; k < e.size(); ++k) EXPECT_TRUE(e[k].ood) << e[k].name;
  }
}

}  // namespace hands::envs

namespace hands::envs {

// CUBE.md section 1: a finger's contact flag is +1 when it touches any body, -1 otherwise; with
// the fingers closed on nothing the authors read -1 (PyBullet does not collide a body with
// itself), so the fingers touching each other must not count.
TEST(Cube, FingersClosedOnNothingReadNoContact) {
  const int n = 4;
  Batch b(cube_config(n, "", 1));
  std::vector<float> close(n * 4, 0.f);
  for (int i = 0; i < n; ++i) close[i * 4 + 3] = -1;
  for (int s = 0; s < 4; ++s) b.step(close.data());
  for (int i = 0; i < n; ++i) {
    EXPECT_LT(width(b, i), 0.002) << "closed, env " << i;
    EXPECT_EQ(b.proprio()[6 * i + 4], -1.f) << "env " << i;
    EXPECT_EQ(b.proprio()[6 * i + 5], -1.f) << "env " << i;
  }
}

}  // namespace hands::envs
