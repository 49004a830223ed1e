// The peg tasks against the authors' Meta-World fork (AUDIT-TASKS.md sections 4 and 8): the peg's
// body (size, mass, inertia 1e5, sites), that it does not turn under load (and that rot-peg's
// does), the hole block's geometry (through-hole, 1.5 cm clearance, success needs the tip 1.6 cm
// in), and the reward on hand-built states against the fork's formulas written out here.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "envs/task.hpp"
#include "tests/envs/task_scene.hpp"
#include "envs/tasks/caging.hpp"
#include "envs/tasks/peg.hpp"

namespace hands::envs {

namespace {

constexpr int kFrameSkip = test::TaskScene::kFrameSkip;
const Vec3 kPeg = {0.1, 0.6, 0.02}, kBox = {-0.3, 0.55, 0.0};

Layout peg_layout(const Vec3& peg, const Vec3& box) {
  Layout l;
  l.pos[0] = peg;
  l.pos[1] = box;
  return l;
}

// One env of a peg task, reset the way Batch resets it (arm settled at hand_init with the
// fingers open, peg and box placed, a 10 env-step hold), and its peg task.
class PegScene : public test::TaskScene {
 public:
  explicit PegScene(const std::string& task, const Vec3& peg = kPeg, const Vec3& box = kBox)
      : TaskScene(task, peg_layout(peg, box)), peg_task_(dynamic_cast<const PegTask*>(task_.get())) {
    EXPECT_NE(peg_task_, nullptr);
  }

  // Puts the peg's centre at c with yaw 0, at rest, and recomputes positions.
  void put_peg(const Vec3& c) {
    mjtNum* q = d_->qpos + m_->jnt_qposadr[peg_joint()];
    for (int k = 0; k < 3; ++k) q[k] = c[k];
    q[3] = 1;
    q[4] = q[5] = q[6] = 0;
    for (int k = 0; k < 6; ++k) d_->qvel[m_->jnt_dofadr[peg_joint()] + k] = 0;
    mj_forward(m_, d_);
  }
  int peg_joint() const { return mj_name2id(m_, mjOBJ_JOINT, "peg_free"); }
  int peg_body() const { return mj_name2id(m_, mjOBJ_BODY, "peg"); }
  const mjtNum* peg_quat() const { return d_->xquat + 4 * peg_body(); }
  Vec3 peg_pos() const {
    const mjtNum* p = d_->xpos + 3 * peg_body();
    return {p[0], p[1], p[2]};
  }
  Vec3 site(const char* name) const {
    const int id = mj_name2id(m_, mjOBJ_SITE, name);
    EXPECT_GE(id, 0) << name;
    if (id < 0) return {0, 0, 0};
    return {d_->site_xpos[3 * id], d_->site_xpos[3 * id + 1], d_->site_xpos[3 * id + 2]};
  }
  // Contacts between the peg and any geom of the box.
  int peg_box_contacts() const {
    const int box = mj_name2id(m_, mjOBJ_BODY, "box");
    int n = 0;
    for (int c = 0; c < d_->ncon; ++c) {
      const int b1 = m_->geom_bodyid[d_->contact[c].geom1], b2 = m_->geom_bodyid[d_->contact[c].geom2];
      if ((b1 == peg_body() && b2 == box) || (b2 == peg_body() && b1 == box)) ++n;
    }
    return n;
  }
  const PegTask& task() const { return *peg_task_; }

 private:
  const PegTask* peg_task_ = nullptr;
};

// The angle (degrees) between two orientations.
double angle_deg(const mjtNum* a, const mjtNum* b) {
  const double dot = std::abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]);
  return 2.0 * std::acos(std::min(1.0, dot)) * 180.0 / M_PI;
}

Vec3 add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double norm(const Vec3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

// Meta-World's reward_utils (tolerance with the long-tail sigmoid, hamacher_product,
// rect_prism_tolerance), written out again so these tests do not lean on envs/reward.hpp.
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
double fork_prism(const Vec3& p, const Vec3& zero, const Vec3& one) {
  for (int k = 0; k < 3; ++k) {
    const bool in = one[k] >= zero[k] ? (zero[k] <= p[k] && p[k] <= one[k])
                                      : (one[k] <= p[k] && p[k] <= zero[k]);
    if (!in) return 1.0;
  }
  return (p[0] - zero[0]) / (one[0] - zero[0]) * (p[1] - zero[1]) / (one[1] - zero[1]) *
         (p[2] - zero[2]) / (one[2] - zero[2]);
}

// What the fork's compute_reward (sawyer_peg_insertion_side_v2.py; the hard file adds near_peg)
// gives in the scene's current state. `head_init`, `tcp_init`: read at reset; `obj_init`: the
// placed peg position; `action`: the gripper command.
struct ForkInit {
  Vec3 head_init, tcp_init, obj_init;
};
double fork_peg_reward(const PegScene& s, const ForkInit& init, double action, bool hard) {
  const Vec3 tcp = s.robot().tcp(s.d_const()), obj = s.site("peg_grasp"), head = s.site("peg_head");
  const Vec3 target = s.site("hole");
  const double tcp_opened = s.robot().opening(s.d_const());
  const auto weighted = [](const Vec3& a, const Vec3& b) {
    return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + 4 * (a[1] - b[1]) * (a[1] - b[1]) +
                     4 * (a[2] - b[2]) * (a[2] - b[2]));
  };
  const double tcp_to_obj = norm(sub(obj, tcp));
  const double obj_to_target = weighted(head, target);
  double in_place = fork_tolerance(obj_to_target, 0, 0.07, weighted(init.head_init, target));
  const double box1 = fork_prism(head, s.site("collision_box_1_zero"), s.site("collision_box_1_one"));
  const double box2 = fork_prism(head, s.site("collision_box_2_zero"), s.site("collision_box_2_one"));
  in_place = fork_hamacher(in_place, fork_hamacher(box2, box1));
  // _gripper_caging_reward(obj_radius 0.0075, pad_success_thresh 0.03, xz_thresh 0.005,
  // high_density).
  const Vec3 lp = s.robot().left_pad(s.d_const()), rp = s.robot().right_pad(s.d_const());
  double lr[2];
  const double pad_y[2] = {lp[1], rp[1]};
  for (int i = 0; i < 2; ++i) {
    lr[i] = fork_tolerance(std::abs(pad_y[i] - obj[1]), 0.0075, 0.03,
                           std::abs(std::abs(pad_y[i] - init.obj_init[1]) - 0.03));
  }
  const double caging_y = fork_hamacher(lr[0], lr[1]);
  const double xz_margin = std::hypot(init.obj_init[0] - init.tcp_init[0],
                                      init.obj_init[2] - init.tcp_init[2]) - 0.005;
  const double caging_xz =
      fork_tolerance(std::hypot(tcp[0] - obj[0], tcp[2] - obj[2]), 0, 0.005, xz_margin);
  const double closed = std::min(std::max(0.0, action), 1.0);
  const double caging = fork_hamacher(caging_y, caging_xz);
  const double gripping = caging > 0.97 ? closed : 0.0;
  double object_grasped = (fork_hamacher(caging, gripping) + caging) / 2;
  const bool lifted = tcp_to_obj < 0.08 && tcp_opened > 0 && obj[2] - 0.01 > init.obj_init[2];
  if (lifted) object_grasped = 1;
  double reward = fork_hamacher(object_grasped, in_place);
  if (lifted) reward += 1 + 5 * in_place;
  if (obj_to_target <= 0.07) reward = 10;
  if (hard) reward += 0.01 * fork_tolerance(tcp_to_obj, 0, 0.1, norm(sub(obj, init.tcp_init)));
  return reward;
}

}  // namespace

// ---- the peg's body -------------------------------------------------------------------------

TEST(PegBody, SizeMassInertiaAndSitesAsTheReference) {
  for (const char* name : {"peg-insert-side", "peg-insert-side-hard", "peg-insert-side-rot-gripper",
                           "peg-insert-side-rot-peg"}) {
    SCOPED_TRACE(name);
    PegScene s(name);
    const mjModel* m = s.m();
    const int peg = s.peg_body();
    EXPECT_NEAR(m->body_mass[peg], 0.1, 1e-9);
    const int geom = mj_name2id(m, mjOBJ_GEOM, "peg_geom");
    ASSERT_GE(geom, 0);
    EXPECT_EQ(m->geom_type[geom], mjGEOM_BOX);
    EXPECT_NEAR(m->geom_size[3 * geom], 0.12, 1e-9);
    EXPECT_NEAR(m->geom_size[3 * geom + 1], 0.015, 1e-9);
    EXPECT_NEAR(m->geom_size[3 * geom + 2], 0.015, 1e-9);
    for (int k = 0; k < 3; ++k) {
      if (std::string(name) == "peg-insert-side-rot-peg") {
        // The turnable peg: the inertia of a 0.1 kg box of its size.
        EXPECT_LT(m->body_inertia[3 * peg + k], 1e-3);
      } else {
        EXPECT_NEAR(m->body_inertia[3 * peg + k], 1e5, 1e-3);
      }
    }
    // Sites in the peg's frame: head 2 cm inside the -x tip, grasp point (+0.03, 0, +0.01).
    const struct {
      const char* site;
      Vec3 pos;
    } sites[] = {{"peg_head", {-0.1, 0, 0}}, {"peg_tail", {0.1, 0, 0}}, {"peg_grasp", {0.03, 0, 0.01}}};
    for (const auto& e : sites) {
      const int id = mj_name2id(m, mjOBJ_SITE, e.site);
      ASSERT_GE(id, 0) << e.site;
      EXPECT_EQ(m->site_bodyid[id], peg) << e.site;
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(m->site_pos[3 * id + k], e.pos[k], 1e-9) << e.site;
    }
    // Placed at z 0.02, the peg settles onto the table (half height 0.015; the soft contact lets
    // it sink ~1 mm).
    EXPECT_NEAR(s.peg_pos()[2], 0.015, 0.002);
  }
}

TEST(PegBody, DoesNotRotateUnderATorque) {
  // 0.2 N m about z (yaw) and 0.3 N m about y (more than gravity's 0.12 N m, so a normal peg would
  // stand up on its end) for one second: the old peg (inertia ~4e-4) turned over; the reference's
  // 1e5 turns it by ~1e-4 degrees.
  const double torque[3] = {0.0, 0.3, 0.2};
  PegScene s("peg-insert-side");
  mjtNum q0[4];
  for (int k = 0; k < 4; ++k) q0[k] = s.peg_quat()[k];
  const Vec3 p0 = s.peg_pos();
  for (int k = 0; k < 3; ++k) s.d()->xfrc_applied[6 * s.peg_body() + 3 + k] = torque[k];
  s.step(static_cast<int>(1.0 / s.m()->opt.timestep));
  EXPECT_EQ(s.d()->warning[mjWARN_BADQACC].number, 0) << "no simulation reset";
  EXPECT_LT(norm(sub(s.peg_pos(), p0)), 0.002);
  EXPECT_LE(angle_deg(q0, s.peg_quat()), 0.1);

  // rot-peg's peg is the one the gripper can turn: the yaw torque alone turns it a lot.
  PegScene r("peg-insert-side-rot-peg");
  for (int k = 0; k < 4; ++k) q0[k] = r.peg_quat()[k];
  r.d()->xfrc_applied[6 * r.peg_body() + 5] = torque[2];
  r.step(static_cast<int>(0.2 / r.m()->opt.timestep));
  EXPECT_EQ(r.d()->warning[mjWARN_BADQACC].number, 0) << "no simulation reset";
  EXPECT_GT(angle_deg(q0, r.peg_quat()), 10.0);
}

TEST(PegBody, DoesNotRotateWhenPushedAgainstTheBoxEdge) {
  // The peg lies on the table in front of the box's face, straddling the box's +y side edge (half
  // of its width meets the face), and is pushed into it along -x with 5 N. The off-centre contact
  // stops it without turning or tilting it.
  PegScene s("peg-insert-side");
  const double face = kBox[0] + 0.096;
  s.put_peg({face + 0.12 + 0.01, kBox[1] + 0.1, 0.015});
  mjtNum q0[4];
  for (int k = 0; k < 4; ++k) q0[k] = s.peg_quat()[k];
  const double x0 = s.peg_pos()[0];
  s.d()->xfrc_applied[6 * s.peg_body()] = -5.0;
  s.step(static_cast<int>(0.5 / s.m()->opt.timestep));
  EXPECT_EQ(s.d()->warning[mjWARN_BADQACC].number, 0) << "no simulation reset";
  EXPECT_GT(s.peg_box_contacts(), 0) << "the push reaches the box";
  EXPECT_LT(x0 - s.peg_pos()[0], 0.015) << "the box stops the peg";
  EXPECT_LE(angle_deg(q0, s.peg_quat()), 0.1);
}

// ---- the hole -------------------------------------------------------------------------------

TEST(PegHole, SixCentimetreThroughHoleWithOnePointFiveCentimetreClearance) {
  PegScene s("peg-insert-side");
  const Vec3 axis = {kBox[0], kBox[1], kBox[2] + 0.13};  // the hole's centre line at the box centre
  // Centred, the 24 cm peg runs right through the 19.2 cm deep block without touching it.
  s.put_peg(axis);
  EXPECT_EQ(s.peg_box_contacts(), 0) << "no back wall";
  // 3 cm peg, 6 cm hole: 1.5 cm per side in y and in z.
  for (int axis_k : {1, 2}) {
    for (double sign : {-1.0, 1.0}) {
      Vec3 c = axis;
      c[axis_k] += sign * 0.014;
      s.put_peg(c);
      EXPECT_EQ(s.peg_box_contacts(), 0) << "axis " << axis_k << " offset " << sign * 0.014;
      c[axis_k] = axis[axis_k] + sign * 0.016;
      s.put_peg(c);
      EXPECT_GT(s.peg_box_contacts(), 0) << "axis " << axis_k << " offset " << sign * 0.016;
    }
  }
}

TEST(PegHole, SuccessNeedsTheTipOnePointSixCentimetresIn) {
  PegScene s("peg-insert-side");
  const double face = kBox[0] + 0.096;
  EXPECT_NEAR(s.site("hole_mouth")[0], face, 1e-9);
  const auto tip_in = [&](double depth) {
    s.put_peg({face - depth + 0.12, kBox[1], kBox[2] + 0.13});
  };
  tip_in(0.01);
  EXPECT_FALSE(s.success()) << "1 cm in";
  EXPECT_LT(s.reward(), 9.5);
  tip_in(0.015);
  EXPECT_FALSE(s.success()) << "1.5 cm in";
  tip_in(0.017);
  EXPECT_TRUE(s.success()) << "1.7 cm in";
  EXPECT_EQ(s.reward(), 10.0);
  // The test's distance: head 2 cm inside the tip, target box + (0.03, 0, 0.13).
  EXPECT_NEAR(s.task().insertion_error(s.d()), 0.116 - 0.017 - 0.03, 1e-9);
}

// ---- the reward -----------------------------------------------------------------------------

TEST(PegReward, CollisionPrismsInFrontOfTheFace) {
  PegScene s("peg-insert-side");
  const auto head_at = [&](const Vec3& rel) {
    s.put_peg(add(add(kBox, rel), {0.1, 0, 0}));
    return s.task().collision_boxes(s.d());
  };
  // Below the opening: corners (0.11, 0.1, 0.01) -> (0.15, -0.1, 0.096); half way on every axis.
  EXPECT_NEAR(head_at({0.13, 0.0, 0.053}), 0.125, 1e-9);
  // Above it: (0.11, 0.1, 0.16) -> (0.17, -0.1, 0.19).
  EXPECT_NEAR(head_at({0.14, 0.0, 0.175}), 0.125, 1e-9);
  EXPECT_NEAR(head_at({0.14, 0.05, 0.175}), 0.5 * 0.25 * 0.5, 1e-9);
  // In front of the opening and anywhere else: 1.
  EXPECT_NEAR(head_at({0.13, 0.0, 0.13}), 1.0, 1e-12);
  EXPECT_NEAR(head_at({0.3, 0.0, 0.05}), 1.0, 1e-12);
}

TEST(PegReward, AtResetItIsTheForksFormula) {
  for (const char* name : {"peg-insert-side", "peg-insert-side-hard"}) {
    SCOPED_TRACE(name);
    const bool hard = std::string(name) == "peg-insert-side-hard";
    const Vec3 peg = hard ? Vec3{0.0, 0.85, 0.02} : kPeg;
    const Vec3 box = hard ? Vec3{-0.525, 0.55, 0.0} : kBox;
    PegScene s(name, peg, box);
    const ForkInit init = {s.site("peg_head"), s.robot().tcp(s.d()), peg};
    EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, -1.0, hard), 1e-5);
    EXPECT_GT(s.reward(), 0.0);
    // Moving the hand changes it the same way.
    s.hold_hand({peg[0] + 0.05, peg[1], 0.1}, -1.f, 40 * kFrameSkip);
    EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, -1.0, hard), 1e-5);
  }
}

TEST(PegReward, CagingTermReadsTheGripperAction) {
  // Fingers closed empty at the table, then the peg put so that its grasp point is exactly at the
  // tcp: both pads are within (0.0075, 0.03) of it in y and the tcp is on it in x-z, so caging = 1
  // and the high-density caging reward is (hamacher(1, g) + 1) / 2 = (g + 1) / 2 for the gripper
  // action g clipped to [0, 1]. The peg is not lifted (grasp point below 0.03), so the reward is
  // hamacher(caging reward, in_place).
  PegScene s("peg-insert-side");
  const ForkInit init = {s.site("peg_head"), s.robot().tcp(s.d()), kPeg};
  s.hold_hand({0.2, 0.75, 0.05}, 1.f, 40 * kFrameSkip);
  const Vec3 tcp = s.robot().tcp(s.d());
  s.put_peg(sub(tcp, {0.03, 0, 0.01}));
  const Vec3 grasp = s.site("peg_grasp");
  ASSERT_LT(norm(sub(grasp, tcp)), 1e-9);
  ASSERT_LT(grasp[2], 0.03) << "not lifted";
  for (const Vec3& pad : {s.robot().left_pad(s.d()), s.robot().right_pad(s.d())}) {
    ASSERT_GT(std::abs(pad[1] - grasp[1]), 0.0075);
    ASSERT_LT(std::abs(pad[1] - grasp[1]), 0.03);
  }
  const double in_place = fork_hamacher(
      fork_tolerance(s.task().insertion_error(s.d()), 0, 0.07,
                     [&] {
                       const Vec3 h = init.head_init, g = s.site("hole");
                       return std::sqrt((h[0] - g[0]) * (h[0] - g[0]) + 4 * (h[1] - g[1]) * (h[1] - g[1]) +
                                        4 * (h[2] - g[2]) * (h[2] - g[2]));
                     }()),
      s.task().collision_boxes(s.d()));
  ASSERT_GT(in_place, 0.0);
  for (double g : {-1.0, 0.0, 0.5, 1.0}) {
    s.set_grip(static_cast<float>(g));
    const double caging = (std::clamp(g, 0.0, 1.0) + 1.0) / 2.0;
    EXPECT_NEAR(s.reward(), fork_hamacher(caging, in_place), 1e-6) << "action " << g;
    EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, g, false), 1e-6) << "action " << g;
  }
  // The action matters: a closing command earns more than an open one.
  s.set_grip(1.f);
  const double closing = s.reward();
  s.set_grip(-1.f);
  EXPECT_GT(closing, s.reward() + 0.002);
}

TEST(PegReward, LiftedPegEarnsOnePlusSixInPlace) {
  // Held 1 cm up or more (grasp point above obj_init's z + 0.01 with the tcp within 8 cm), the
  // caging term is replaced by 1: reward = hamacher(1, in_place) + 1 + 5 in_place = 1 + 6 in_place.
  PegScene s("peg-insert-side");
  const ForkInit init = {s.site("peg_head"), s.robot().tcp(s.d()), kPeg};
  s.hold_hand({0.0, 0.55, 0.2}, 1.f, 40 * kFrameSkip);
  s.put_peg(sub(s.robot().tcp(s.d()), {0.03, 0, 0.01}));
  const double margin = [&] {
    const Vec3 h = init.head_init, g = s.site("hole");
    return std::sqrt((h[0] - g[0]) * (h[0] - g[0]) + 4 * (h[1] - g[1]) * (h[1] - g[1]) +
                     4 * (h[2] - g[2]) * (h[2] - g[2]));
  }();
  const double in_place = fork_hamacher(
      fork_tolerance(s.task().insertion_error(s.d()), 0, 0.07, margin), s.task().collision_boxes(s.d()));
  for (float g : {-1.f, 1.f}) {
    s.set_grip(g);
    EXPECT_NEAR(s.reward(), 1.0 + 6.0 * in_place, 1e-6);
    EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, g, false), 1e-6);
  }
  // Near the table, with the tcp 2 cm above the grasp point: 4 mm above the peg's resting height
  // (grasp point at 0.029, not above obj_init's 0.02 + 0.01) is not lifted yet, 6 mm is.
  s.hold_hand({0.0, 0.55, 0.095}, 1.f, 40 * kFrameSkip);
  const Vec3 tcp = s.robot().tcp(s.d());
  s.put_peg({tcp[0] - 0.03, tcp[1], 0.019});
  EXPECT_LT(s.reward(), 1.0);
  EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, 1.0, false), 1e-6);
  s.put_peg({tcp[0] - 0.03, tcp[1], 0.021});
  EXPECT_GE(s.reward(), 1.0);
  EXPECT_NEAR(s.reward(), fork_peg_reward(s, init, 1.0, false), 1e-6);
}

TEST(PegReward, HardVariantAddsNearPegAndStaysTenAtSuccess) {
  const Vec3 peg = {0.0, 0.35, 0.02}, box = {-0.525, 0.55, 0.0};
  PegScene s("peg-insert-side-hard", peg, box);
  const ForkInit init = {s.site("peg_head"), s.robot().tcp(s.d()), peg};
  // The hand 6 cm from the grasp point: inside near_peg's 0.1 bound, so the term is 0.01.
  s.hold_hand({0.0, 0.55, 0.15}, -1.f, 40 * kFrameSkip);  // up first, clear of the peg
  s.hold_hand({0.03, 0.35, 0.11}, -1.f, 40 * kFrameSkip);
  const double with_near = fork_peg_reward(s, init, -1.0, true);
  EXPECT_NEAR(s.reward(), with_near, 1e-5);
  EXPECT_NEAR(with_near - fork_peg_reward(s, init, -1.0, false), 0.01, 1e-9);
  // At success the fork gives 10 + 0.01 near_peg; the project keeps 10 (10 iff success).
  s.put_peg({box[0] + 0.096 - 0.03 + 0.12, box[1], 0.13});
  ASSERT_TRUE(s.success());
  EXPECT_EQ(s.reward(), 10.0);
}

// ---- the caging helper on its own -----------------------------------------------------------

TEST(CagingReward, HandComputedValues) {
  CagingParams p;
  p.obj_radius = 0.0075;
  p.pad_success_thresh = 0.03;
  p.object_reach_radius = 0.01;
  p.xz_thresh = 0.005;
  CagingInputs in;
  in.obj = {0.1, 0.6, 0.025};
  in.obj_init = in.obj;
  in.tcp = in.obj;
  in.tcp_init = {0.0, 0.6, 0.155};
  // Pads 2 cm either side: caging 1, so the result is the gripper effort (plain), its mean with 1
  // (high density) or with the reach term 1 (medium).
  in.left_pad = {0.1, 0.62, 0.03};
  in.right_pad = {0.1, 0.58, 0.03};
  in.gripper_action = 0.6;
  p.density = CagingParams::Density::Plain;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.6, 1e-12);
  p.density = CagingParams::Density::High;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.8, 1e-12);
  p.density = CagingParams::Density::Medium;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.8, 1e-12);
  in.gripper_action = -0.5;  // opening commands count as 0
  p.density = CagingParams::Density::High;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.5, 1e-12);
  // Pads 5 cm out: each pad's tolerance is 1 / (9 (0.02 / 0.02)^2 + 1) = 0.1, caging_y =
  // hamacher(0.1, 0.1) = 0.01 / 0.19; below 0.97, so gripping is 0 and high density halves it.
  in.left_pad = {0.1, 0.65, 0.03};
  in.right_pad = {0.1, 0.55, 0.03};
  in.gripper_action = 1.0;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.5 * (0.01 / 0.19), 1e-12);
  p.density = CagingParams::Density::Plain;
  EXPECT_NEAR(gripper_caging_reward(in, p), 0.0, 1e-12);
}

}  // namespace hands::envs
