// The objects of soccer, button-press and handle-press-side against the authors' Meta-World fork
// (AUDIT-TASKS.md sections 6-9 and 12): the ball keeps rolling, the button's travel, spring and
// success displacement, the handle is a slider that stays where it is pushed, and the rewards on
// hand-built states equal the fork's formulas written out here independently.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "envs/reward.hpp"
#include "envs/task.hpp"
#include "tests/envs/task_scene.hpp"

namespace hands::envs {

namespace {

constexpr int kFrameSkip = test::TaskScene::kFrameSkip;

// One env of a task, reset the way Batch resets (arm settled at hand_init with the fingers open,
// objects placed, a short hold), with direct access to its state.
class Scene : public test::TaskScene {
 public:
  using TaskScene::TaskScene;

  // hold_hand with one joint held at `value` (position and velocity reset every step), for
  // states the hand should not disturb.
  void hold_hand_pinned(const Vec3& hand, float grip, int steps, const char* joint_name,
                        double value) {
    hold_hand(hand, grip, 0);
    for (int s = 0; s < steps; ++s) {
      qpos(joint_name) = value;
      qvel(joint_name)[0] = 0;
      mj_step(m_, d_);
    }
    qpos(joint_name) = value;
    qvel(joint_name)[0] = 0;
    mj_forward(m_, d_);
  }
  // Missing names fail the test and read as NaN (or write to a scratch slot), never out of bounds.
  Vec3 site(const char* name) const {
    const int id = mj_name2id(m_, mjOBJ_SITE, name);
    if (id < 0) return missing(name);
    return {d_->site_xpos[3 * id], d_->site_xpos[3 * id + 1], d_->site_xpos[3 * id + 2]};
  }
  Vec3 body(const char* name) const {
    const int id = mj_name2id(m_, mjOBJ_BODY, name);
    if (id < 0) return missing(name);
    return {d_->xpos[3 * id], d_->xpos[3 * id + 1], d_->xpos[3 * id + 2]};
  }
  int joint(const char* name) const {
    const int id = mj_name2id(m_, mjOBJ_JOINT, name);
    if (id < 0) ADD_FAILURE() << "the model has no joint '" << name << "'";
    return id;
  }
  mjtNum* qpos_ptr(const char* joint_name) {
    const int j = joint(joint_name);
    return j < 0 ? scratch_ : d_->qpos + m_->jnt_qposadr[j];
  }
  mjtNum& qpos(const char* joint_name) { return *qpos_ptr(joint_name); }
  mjtNum* qvel(const char* joint_name) {
    const int j = joint(joint_name);
    return j < 0 ? scratch_ : d_->qvel + m_->jnt_dofadr[j];
  }
  double joint_range(const char* joint_name, int k) const {
    const int j = joint(joint_name);
    return j < 0 ? NAN : m_->jnt_range[2 * j + k];
  }
  double joint_stiffness(const char* joint_name) const {
    const int j = joint(joint_name);
    return j < 0 ? NAN : m_->jnt_stiffness[j];
  }
  double joint_damping(const char* joint_name) const {
    const int j = joint(joint_name);
    return j < 0 ? NAN : m_->dof_damping[m_->jnt_dofadr[j]];
  }
  int joint_type(const char* joint_name) const {
    const int j = joint(joint_name);
    return j < 0 ? -1 : m_->jnt_type[j];
  }

 private:
  mjtNum scratch_[7] = {};

  static Vec3 missing(const char* name) {
    ADD_FAILURE() << "the model has no '" << name << "'";
    return {NAN, NAN, NAN};
  }
};

Layout one(const Vec3& a, const Vec3& b = {}) {
  Layout l;
  l.pos[0] = a;
  l.pos[1] = b;
  return l;
}

double norm3(double x, double y, double z) { return std::sqrt(x * x + y * y + z * z); }

// Meta-World's reward_utils.tolerance(x, bounds, margin, sigmoid='long_tail') and
// hamacher_product, written out again so the reward tests do not lean on envs/reward.hpp.
double fork_tolerance(double x, double lo, double hi, double margin) {
  if (x >= lo && x <= hi) return 1.0;
  if (margin == 0) return 0.0;
  const double d = (x < lo ? lo - x : x - hi) / margin;
  return 1.0 / ((d * 3.0) * (d * 3.0) + 1.0);
}
double fork_hamacher(double a, double b) {
  const double denom = a + b - a * b;
  return denom > 0 ? a * b / denom : 0.0;
}

}  // namespace

// ---- soccer ---------------------------------------------------------------------------------

TEST(SoccerBall, KeepsRollingAfterAPush) {
  // The fork's ball (condim 3, no rolling friction) rolls 0.17 m in 2 s after a 0.2 m/s push; the
  // old ball (condim 6, rolling friction 0.002) stopped after ~2.6 cm.
  Scene s("soccer", one({0.05, 0.65, 0.03}, {-0.3, 0.9, 0}));
  const Vec3 start = s.body("ball");
  EXPECT_NEAR(start[2], 0.026, 0.002) << "the ball rests on its 2.6 cm radius";
  s.qvel("ball_free")[0] = -0.2;  // roll towards -x, away from hand and goal
  s.step(static_cast<int>(2.0 / s.m()->opt.timestep));
  const Vec3 end = s.body("ball");
  const double rolled = std::hypot(end[0] - start[0], end[1] - start[1]);
  EXPECT_GT(rolled, 0.12);
  EXPECT_LT(rolled, 0.4);
  // Still rolling at the end.
  EXPECT_GT(std::abs(s.qvel("ball_free")[0]), 0.02);
  const int geom = mj_name2id(s.m(), mjOBJ_GEOM, "ball_geom");
  EXPECT_EQ(s.m()->geom_condim[geom], 3);
  EXPECT_NEAR(s.m()->body_mass[mj_name2id(s.m(), mjOBJ_BODY, "ball")], 0.04, 1e-9);
}

TEST(SoccerGoal, BackBlockAtTheTargetSideWallsAtPlusMinus9cm) {
  // Goal interior +-0.09, solid back block from the target point backwards: a ball rolled
  // straight in gets no further than one radius short of the target (then, still spinning, it
  // rolls back out: nothing in the goal holds it, as in the fork). Success is tested each step.
  Scene s("soccer", one({-0.1, 0.62, 0.03}, {-0.1, 0.88, 0}));
  const Vec3 goal = s.site("goal");
  EXPECT_FALSE(s.success());
  s.qvel("ball_free")[1] = 0.5;
  double deepest = 0;
  bool scored = false;
  for (int k = 0; k < 400; ++k) {
    s.step(kFrameSkip);
    deepest = std::max(deepest, s.body("ball")[1]);
    scored = scored || s.success();
  }
  EXPECT_NEAR(deepest, goal[1] - 0.026, 0.004) << "stopped by the back block";
  EXPECT_TRUE(scored);
  // A ball rolled at a side wall (x = target + 0.095) stops at the mouth, 6.4 cm in front.
  Scene w("soccer", one({-0.1 + 0.095, 0.62, 0.03}, {-0.1, 0.88, 0}));
  w.qvel("ball_free")[1] = 0.5;
  double furthest = 0;
  for (int k = 0; k < 160; ++k) {
    w.step(kFrameSkip);
    furthest = std::max(furthest, w.body("ball")[1]);
  }
  EXPECT_NEAR(furthest, goal[1] - 0.064 - 0.026, 0.004);
}

// The fork's soccer reward (sawyer_soccer_v2.py), from the state, for a scene reset at `layout`.
double fork_soccer_reward(Scene& s, const Vec3& init_tcp, const Vec3& ball_init,
                          double init_right_pad_y, double init_left_pad_y) {
  const Vec3 tcp = s.robot().tcp(s.d()), b = s.body("ball"), g = s.site("goal");
  const double tcp_to_obj = norm3(b[0] - tcp[0], b[1] - tcp[1], b[2] - tcp[2]);
  const double target_to_obj = norm3(3 * (b[0] - g[0]), b[1] - g[1], b[2] - g[2]);
  const double target_to_obj_init =
      norm3(3 * (b[0] - ball_init[0]), b[1] - ball_init[1], b[2] - ball_init[2]);
  const double near_ball = fork_tolerance(
      tcp_to_obj, 0, 0.1, norm3(b[0] - init_tcp[0], b[1] - init_tcp[1], b[2] - init_tcp[2]));
  double in_place = fork_tolerance(target_to_obj, 0, 0.07, target_to_obj_init);
  const double goal_line = g[1] - 0.1;
  if (b[1] > goal_line && std::abs(b[0] - g[0]) > 0.1) {
    in_place = std::clamp(in_place - 2 * ((b[1] - goal_line) / (1 - goal_line)), 0.0, 1.0);
  }
  // _gripper_caging_reward (soccer's own): obj_radius 0.013.
  const double r = 0.013, pad = 0.05, grip = r + 0.01, xz_ok = 0.005;
  const double dl = s.robot().left_pad(s.d())[1] - b[1], dr = b[1] - s.robot().right_pad(s.d())[1];
  const double mr = std::abs(std::abs(b[1] - init_right_pad_y) - pad);
  const double ml = std::abs(std::abs(b[1] - init_left_pad_y) - pad);
  const double y_caging = fork_hamacher(fork_tolerance(dr, r, pad, mr), fork_tolerance(dl, r, pad, ml));
  const double y_gripping =
      fork_hamacher(fork_tolerance(dr, r, grip, mr), fork_tolerance(dl, r, grip, ml));
  const double xz = std::hypot(tcp[0] - b[0], tcp[2] - b[2]);
  const double xz_margin = std::hypot(ball_init[0] - init_tcp[0], ball_init[2] - init_tcp[2]) - xz_ok;
  const double caging = fork_hamacher(y_caging, fork_tolerance(xz, 0, xz_ok, xz_margin));
  const double gripping = caging > 0.95 ? y_gripping : 0.0;
  double reward = 3 * ((caging + gripping) / 2) + 6.5 * in_place + near_ball;
  if (target_to_obj < 0.07) reward = 10;
  return reward;
}

TEST(SoccerReward, EqualsTheForksFormulaOnHandBuiltStates) {
  const Vec3 ball0 = {-0.12, 0.64, 0.03}, goal = {-0.05, 0.86, 0};
  Scene s("soccer", one(ball0, goal));
  const Vec3 init_tcp = s.robot().tcp(s.d());
  const Vec3 ball_init = {ball0[0], ball0[1], 0.03};  // the fork's obj_init_pos
  // The fork reads the pads' initial positions at construction, with the arm at qpos0.
  mjData* d0 = mj_makeData(s.m());
  mj_forward(s.m(), d0);
  const double init_r = d0->geom_xpos[3 * s.robot().right_pad_geom + 1];
  const double init_l = d0->geom_xpos[3 * s.robot().left_pad_geom + 1];
  mj_deleteData(d0);

  // At reset: the ball has not moved, so in_place's margin is only its 4 mm settle and the term
  // is ~0; the reward is ~3 * caging + near_ball, well below the old 3 * reach + 6.5 * 0.1.
  const double r0 = s.reward();
  EXPECT_NEAR(r0, fork_soccer_reward(s, init_tcp, ball_init, init_r, init_l), 1e-5);
  EXPECT_LT(r0, 0.5);

  struct Case {
    Vec3 ball, hand;
    float grip;
  };
  const Case cases[] = {
      {{-0.12, 0.64, 0.03}, {-0.12, 0.64, 0.026 + 0.045}, -1.f},  // open pads around the ball
      {{-0.12, 0.64, 0.03}, {-0.12, 0.64, 0.026 + 0.045}, 1.f},   // closed on it
      {{-0.08, 0.74, 0.03}, {-0.08, 0.66, 0.10}, -1.f},           // pushed halfway, hand behind
      {{-0.06, 0.80, 0.03}, {-0.06, 0.62, 0.15}, -1.f},           // close to the mouth
      {{0.10, 0.83, 0.03}, {-0.1, 0.55, 0.2}, -1.f},              // beside the goal: penalty
      {{-0.05, 0.81, 0.03}, {-0.1, 0.55, 0.2}, -1.f},             // within 0.07: success
  };
  for (const Case& c : cases) {
    s.hold_hand({c.hand[0], c.hand[1], c.hand[2] + 0.12}, c.grip, 1500);  // from above
    s.hold_hand(c.hand, c.grip, 1500);
    double* q = s.qpos_ptr("ball_free");
    q[0] = c.ball[0];
    q[1] = c.ball[1];
    q[2] = 0.026;
    q[3] = 1;
    q[4] = q[5] = q[6] = 0;
    for (int k = 0; k < 6; ++k) s.qvel("ball_free")[k] = 0;
    mj_forward(s.m(), s.d());
    const double want = fork_soccer_reward(s, init_tcp, ball_init, init_r, init_l);
    const bool success = std::hypot(c.ball[0] - goal[0], c.ball[1] - goal[1], 0.026) <= 0.07;
    EXPECT_EQ(s.success(), success);
    if (success) {
      EXPECT_EQ(s.reward(), 10.0);
    } else {
      EXPECT_NEAR(s.reward(), std::min(want, 9.5), 1e-5) << c.ball[0] << " " << c.ball[1];
    }
  }
  // The goal-line case loses its in-place term entirely (6.5 * in_place would be > 1.5).
  EXPECT_LT(s.reward(), 10.1);
}

TEST(SoccerReward, OpenPadsAroundTheBallEarnTheCagingTerm) {
  // The caging term (3 of the reward) is only high with the pads straddling the ball in y and the
  // tcp at its centre in x-z.
  const Vec3 ball0 = {-0.12, 0.64, 0.03};
  Scene s("soccer", one(ball0, {-0.05, 0.86, 0}));
  s.hold_hand({-0.12, 0.64, 0.026 + 0.045 + 0.12}, -1.f, 1500);
  s.hold_hand({-0.12, 0.64, 0.026 + 0.045}, -1.f, 1500);
  double* q = s.qpos_ptr("ball_free");
  q[0] = ball0[0];
  q[1] = ball0[1];
  q[2] = 0.026;
  mj_forward(s.m(), s.d());
  const double at_ball = s.reward();
  // 4 cm beside it in x: the pads still straddle the ball in y, but the x-z term falls off
  // (tolerance band 5 mm). The old reach term (tcp within 5.6 cm) paid both the same.
  s.hold_hand({-0.12 + 0.04, 0.64, 0.026 + 0.045 + 0.12}, -1.f, 1500);
  s.hold_hand({-0.12 + 0.04, 0.64, 0.026 + 0.045}, -1.f, 1500);
  q[0] = ball0[0];
  q[1] = ball0[1];
  q[2] = 0.026;
  mj_forward(s.m(), s.d());
  const double beside = s.reward();
  EXPECT_GT(at_ball - beside, 1.0) << at_ball << " vs " << beside;
}

// ---- button-press ---------------------------------------------------------------------------

TEST(Button, FacePositionTravelAndSpringAsTheFork) {
  const Vec3 box = {-0.1, 0.875, 0.115};
  Scene s("button-press", one(box));
  // (The spring's preload sits the button 0.6 mm into its soft rest stop.)
  EXPECT_NEAR(s.site("button_face")[1], box[1] - 0.193, 1e-3);
  EXPECT_NEAR(s.site("hole")[1], box[1] - 0.10, 1e-9);
  EXPECT_NEAR(s.joint_range("button_slide", 1) - s.joint_range("button_slide", 0), 0.06, 1e-9);
  EXPECT_NEAR(s.joint_stiffness("button_slide"), 0.5, 1e-9);
  EXPECT_NEAR(s.joint_damping("button_slide"), 1.0, 1e-9);
  EXPECT_NEAR(s.m()->body_mass[mj_name2id(s.m(), mjOBJ_BODY, "button")], 0.01, 1e-9);
  // The spring is weak and preloaded (reference 0.5 m out): a steady 0.27 N push holds the
  // button 4 cm in (0.5 N/m * (0.5 + 0.04) = 0.27 N); the old 60 N/m spring gave 4.5 mm.
  // Damping 1 on a 0.5 N/m spring: a 2 s time constant, so wait 12 s.
  const int body = mj_name2id(s.m(), mjOBJ_BODY, "button");
  s.d()->xfrc_applied[6 * body + 1] = 0.27;
  s.step(static_cast<int>(12.0 / s.m()->opt.timestep));
  EXPECT_NEAR(s.qpos("button_slide"), 0.04, 0.002);
  // Released, it returns to the rest stop.
  s.d()->xfrc_applied[6 * body + 1] = 0;
  s.step(static_cast<int>(12.0 / s.m()->opt.timestep));
  EXPECT_NEAR(s.qpos("button_slide"), 0.0, 0.003);
}

TEST(Button, SuccessNeedsTheSoftLimitOverdriven) {
  Scene s("button-press", one({-0.1, 0.875, 0.115}));
  // Success is the button point within 0.02 of the hole: 0.073 of travel, past the 0.06 limit.
  s.qpos("button_slide") = 0.072;
  mj_forward(s.m(), s.d());
  EXPECT_FALSE(s.success());
  s.qpos("button_slide") = 0.074;
  mj_forward(s.m(), s.d());
  EXPECT_TRUE(s.success());
  s.qpos("button_slide") = 0.02;  // the old success point
  mj_forward(s.m(), s.d());
  EXPECT_FALSE(s.success());
  // A sustained push overdrives MuJoCo's soft joint limit until the head meets the housing
  // (0.082): the limit gives ~2.4 mm per 10 N, so a 1 N push holds the button at the limit and
  // a 50 N push (the hand's weld gives far more) passes the success point.
  s.qpos("button_slide") = 0;
  const int body = mj_name2id(s.m(), mjOBJ_BODY, "button");
  s.d()->xfrc_applied[6 * body + 1] = 1.0;
  s.step(2000);
  EXPECT_NEAR(s.qpos("button_slide"), 0.06, 0.01);
  EXPECT_FALSE(s.success());
  s.d()->xfrc_applied[6 * body + 1] = 50.0;
  s.step(2000);
  EXPECT_GT(s.qpos("button_slide"), 0.074);
  EXPECT_LT(s.qpos("button_slide"), 0.09) << "stopped by the housing";
  EXPECT_TRUE(s.success());
}

double fork_button_reward(Scene& s, const Vec3& init_tcp) {
  const Vec3 tcp = s.robot().tcp(s.d()), obj = s.site("button_face"), hole = s.site("hole");
  const double tcp_to_obj = norm3(obj[0] - tcp[0], obj[1] - tcp[1], obj[2] - tcp[2]);
  const double tcp_to_obj_init =
      norm3(obj[0] - init_tcp[0], obj[1] - init_tcp[1], obj[2] - init_tcp[2]);
  const double obj_to_target = std::abs(hole[1] - obj[1]);
  const double obj_to_target_init = std::abs(hole[1] - s.site("button_start")[1]);
  const double tcp_closed = std::max(s.robot().opening(s.d()), 0.0);
  const double near = fork_tolerance(tcp_to_obj, 0, 0.05, tcp_to_obj_init);
  const double pressed = fork_tolerance(obj_to_target, 0, 0.005, obj_to_target_init);
  double reward = 2 * fork_hamacher(tcp_closed, near);
  if (tcp_to_obj <= 0.05) reward += 8 * pressed;
  return reward;
}

TEST(ButtonReward, EqualsTheForksFormulaOnHandBuiltStates) {
  const Vec3 box = {-0.05, 0.86, 0.115};
  Scene s("button-press", one(box));
  const Vec3 init_tcp = s.robot().tcp(s.d());
  // At reset the gripper is open: the fork's "tcp_closed" is the opening, so the reward is
  // 2 * near (the old reward used 1 - opening and gave 0 here). near is 0.1 at one margin beyond
  // the 0.05 band.
  const double margin = distance(s.site("button_face"), init_tcp);
  const double near0 = 1.0 / (9.0 * std::pow((margin - 0.05) / margin, 2) + 1.0);
  EXPECT_NEAR(s.reward(), 2.0 * fork_hamacher(s.robot().opening(s.d()), near0), 1e-5);
  EXPECT_GT(s.reward(), 0.2);
  EXPECT_NEAR(s.reward(), fork_button_reward(s, init_tcp), 1e-5);

  const Vec3 face = s.site("button_face");
  struct Case {
    Vec3 tcp;
    float grip;
    double press;
  };
  const Case cases[] = {
      {{face[0], face[1] - 0.10, face[2]}, -1.f, 0.0},   // open, 10 cm in front
      {{face[0], face[1] - 0.04, face[2]}, -1.f, 0.0},   // open, inside the near band
      {{face[0], face[1] - 0.04, face[2]}, 1.f, 0.0},    // closed there: only 2 * 0.3 * near
      {{face[0], face[1] + 0.01, face[2]}, 1.f, 0.05},   // pressing, 5 cm in
      {{face[0], face[1] + 0.05, face[2]}, -1.f, 0.07},  // 7 cm: just short of success
      {{face[0], face[1] + 0.06, face[2]}, -1.f, 0.08},  // success
  };
  const Vec3 off = [&] {
    const Vec3 t = s.robot().tcp(s.d()), h = s.robot().hand(s.d());
    return Vec3{h[0] - t[0], h[1] - t[1], h[2] - t[2]};
  }();
  for (const Case& c : cases) {
    // Pin the button at the case's travel, bring the tcp in from 10 cm in front, then read.
    s.hold_hand_pinned({c.tcp[0] + off[0], c.tcp[1] - 0.1 + off[1], c.tcp[2] + off[2]}, c.grip,
                       1500, "button_slide", c.press);
    s.hold_hand_pinned({c.tcp[0] + off[0], c.tcp[1] + off[1], c.tcp[2] + off[2]}, c.grip, 1500,
                       "button_slide", c.press);
    const bool success = std::abs(s.site("hole")[1] - s.site("button_face")[1]) <= 0.02;
    EXPECT_EQ(s.success(), success) << c.press;
    if (success) {
      EXPECT_EQ(s.reward(), 10.0);
    } else {
      EXPECT_NEAR(s.reward(), std::min(fork_button_reward(s, init_tcp), 9.5), 1e-5) << c.press;
    }
  }
  // The closed fist 4 cm in front earns 2 * hamacher(0.3, 1) = 0.6 at most: the term pays an
  // open gripper at the button (the fork's quirk), where the old one paid a closed fist.
}

// ---- handle-press-side ----------------------------------------------------------------------

TEST(Handle, IsASliderThatStaysWherePushed) {
  const Vec3 box = {-0.25, 0.6, 0};
  Scene s("handle-press-side", one(box));
  EXPECT_EQ(s.joint_type("handle_slide"), mjJNT_SLIDE);
  EXPECT_NEAR(s.joint_range("handle_slide", 0), -0.1, 1e-9);
  EXPECT_NEAR(s.joint_range("handle_slide", 1), 0.0, 1e-9);
  EXPECT_EQ(s.joint_stiffness("handle_slide"), 0.0);
  EXPECT_NEAR(s.joint_damping("handle_slide"), 30.0, 1e-9);
  // The grip's top at reset: housing + (0.216, 0, 0.171), 0.096 above the press target.
  const Vec3 grip = s.site("grip"), target = s.site("press_target");
  EXPECT_NEAR(grip[0], box[0] + 0.216, 1e-6);
  EXPECT_NEAR(grip[1], box[1], 1e-6);
  EXPECT_NEAR(grip[2], box[2] + 0.171, 5e-4);
  EXPECT_NEAR(grip[2] - target[2], 0.096, 5e-4);
  // Pushed halfway down and released, it stays (no spring; the 2 g handle sinks ~1 mm in 2 s
  // against damping 30), where the old hinge sprang back up.
  s.qpos("handle_slide") = -0.05;
  s.qvel("handle_slide")[0] = 0;
  s.step(static_cast<int>(2.0 / s.m()->opt.timestep));
  EXPECT_NEAR(s.qpos("handle_slide"), -0.05, 0.003);
  EXPECT_NEAR(s.site("grip")[0], box[0] + 0.216, 1e-6) << "straight down, no arc";
  // Success once the grip's top is within 0.02 of the target: 0.076 of travel from reset.
  s.qpos("handle_slide") = -0.075;
  mj_forward(s.m(), s.d());
  EXPECT_FALSE(s.success());
  s.qpos("handle_slide") = -0.078;
  mj_forward(s.m(), s.d());
  EXPECT_TRUE(s.success());
}

TEST(HandleReward, EqualsTheForksFormulaOnHandBuiltStates) {
  const Vec3 box = {-0.3, 0.62, 0};
  Scene s("handle-press-side", one(box));
  const Vec3 init_tcp = s.robot().tcp(s.d()), grip0 = s.site("grip");
  // At reset both terms sit at exactly 0.1 (the margins subtract the 0.02 radius), so the fork's
  // reward is 10 * hamacher(0.1, 0.1) = 10 / 19; with the raw margins (old) it was not. Ours is
  // the fork's shaped part scaled by 0.95 (at most 9.5 before success), 10 at success.
  EXPECT_NEAR(s.reward(), 0.95 * 10.0 / 19.0, 1e-4);

  const double reach_margin = std::abs(distance(grip0, init_tcp) - 0.02);
  const double press_margin = std::abs(grip0[2] - s.site("press_target")[2] - 0.02);
  struct Case {
    double dz_tcp, press;
  };
  const Case cases[] = {{0.10, 0.0}, {0.03, 0.0}, {0.0, -0.03}, {0.0, -0.06}, {0.0, -0.08}};
  for (const Case& c : cases) {
    s.qpos("handle_slide") = 0;
    mj_forward(s.m(), s.d());
    const Vec3 g = s.site("grip");
    const Vec3 t = s.robot().tcp(s.d()), h = s.robot().hand(s.d());
    s.hold_hand({g[0] + h[0] - t[0], g[1] + h[1] - t[1], g[2] + 0.15}, 1.f, 1500);
    s.qpos("handle_slide") = c.press;
    mj_forward(s.m(), s.d());
    // Place the tcp c.dz_tcp above the grip's (pressed) top without touching it.
    const Vec3 g2 = s.site("grip");
    const Vec3 t2 = s.robot().tcp(s.d()), h2 = s.robot().hand(s.d());
    s.hold_hand_pinned({g2[0] + h2[0] - t2[0], g2[1] + h2[1] - t2[1], g2[2] + c.dz_tcp + h2[2] - t2[2]},
                       1.f, 1500, "handle_slide", c.press);
    const Vec3 tcp = s.robot().tcp(s.d()), grip = s.site("grip"), target = s.site("press_target");
    const double reach = fork_tolerance(
        norm3(grip[0] - tcp[0], grip[1] - tcp[1], grip[2] - tcp[2]), 0, 0.02, reach_margin);
    const double to_go = std::abs(grip[2] - target[2]);
    const double in_place = fork_tolerance(to_go, 0, 0.02, press_margin);
    const bool success = to_go <= 0.02;
    EXPECT_EQ(s.success(), success) << c.press;
    const double want = success ? 10.0 : 0.95 * 10.0 * fork_hamacher(reach, in_place);
    EXPECT_NEAR(s.reward(), want, 1e-5) << c.press;
  }
}

}  // namespace hands::envs
