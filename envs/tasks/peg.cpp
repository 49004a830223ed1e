#include "envs/tasks/peg.hpp"

#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/caging.hpp"
#include "envs/tasks/common.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessRadius = 0.07;
// The fork's caging parameters for the peg (sawyer_peg_insertion_side_v2.py compute_reward).
const CagingParams kPegCaging = {.obj_radius = 0.0075,
                                 .pad_success_thresh = 0.03,
                                 .object_reach_radius = 0.01,
                                 .xz_thresh = 0.005,
                                 .desired_gripper_effort = 1.0,
                                 .density = CagingParams::Density::High};
// The expert's stages (EpisodeMemo::phase); memo.v[7] counts agent steps within a stage.
enum Phase { kAbove = 0, kDescend, kClose, kLift, kAlign, kInsert, kDrag };
// EpisodeMemo::v slots.
enum Slot { kInPlaceMargin = 0, kObjInit = 1, kTcpInit = 4, kStageSteps = 7 };

// The fork's rect_prism_tolerance: inside the axis-aligned prism spanned by the corners `zero`
// and `one`, the product over the axes of how far p has come from zero towards one (0 on zero's
// faces, 1 at the corner one); 1 outside the prism.
double prism_tolerance(const Vec3& p, const Vec3& zero, const Vec3& one) {
  double r = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double lo = std::min(zero[k], one[k]), hi = std::max(zero[k], one[k]);
    if (p[k] < lo || p[k] > hi) return 1.0;
    r *= (p[k] - zero[k]) / (one[k] - zero[k]);
  }
  return r;
}

Vec3 memo_vec(const EpisodeMemo& memo, int slot) {
  return {memo.v[slot], memo.v[slot + 1], memo.v[slot + 2]};
}

}  // namespace

void PegTask::bind(const mjModel* m) {
  peg_body_ = require(m, mjOBJ_BODY, "peg");
  peg_joint_ = require(m, mjOBJ_JOINT, "peg_free");
  head_site_ = require(m, mjOBJ_SITE, "peg_head");
  tail_site_ = require(m, mjOBJ_SITE, "peg_tail");
  grasp_site_ = require(m, mjOBJ_SITE, "peg_grasp");
  box_mocap_ = require_mocap(m, "box");
  hole_site_ = require(m, mjOBJ_SITE, "hole");
  prism_zero_[0] = require(m, mjOBJ_SITE, "collision_box_1_zero");
  prism_one_[0] = require(m, mjOBJ_SITE, "collision_box_1_one");
  prism_zero_[1] = require(m, mjOBJ_SITE, "collision_box_2_zero");
  prism_one_[1] = require(m, mjOBJ_SITE, "collision_box_2_one");
}

void PegTask::place(const mjModel* m, mjData* d, const Layout& layout) const {
  set_free_pose(m, d, peg_joint_, layout.pos[0], peg_yaw_);
  set_mocap_pos(d, box_mocap_, layout.pos[1]);
}

Vec3 PegTask::peg_head(const mjData* d) const { return site_pos(d, head_site_); }
Vec3 PegTask::peg_grasp(const mjData* d) const { return site_pos(d, grasp_site_); }
Vec3 PegTask::hole(const mjData* d) const { return site_pos(d, hole_site_); }

Vec3 PegTask::peg_center(const mjData* d) const { return body_pos(d, peg_body_); }

double PegTask::peg_heading(const mjData* d) const {
  const Vec3 h = site_pos(d, head_site_), t = site_pos(d, tail_site_);
  return std::atan2(t[1] - h[1], t[0] - h[0]);
}

double PegTask::insertion_error(const mjData* d) const {
  const Vec3 h = peg_head(d), g = hole(d);
  const double dx = h[0] - g[0], dy = 2.0 * (h[1] - g[1]), dz = 2.0 * (h[2] - g[2]);
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

double PegTask::collision_boxes(const mjData* d) const {
  const Vec3 h = peg_head(d);
  const double below = prism_tolerance(h, site_pos(d, prism_zero_[0]), site_pos(d, prism_one_[0]));
  const double above = prism_tolerance(h, site_pos(d, prism_zero_[1]), site_pos(d, prism_one_[1]));
  return hamacher(above, below);
}

void PegTask::begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                            EpisodeMemo& memo) const {
  memo.v.fill(0);
  // The in-place margin is the head's initial (1, 2, 2)-weighted distance to the target, read
  // after the peg is placed, as the fork's peg-insert-side-hard does. (Its peg-insert-side reads
  // the head before placing the peg, i.e. where the previous episode left it; not reproduced.)
  memo.v[kInPlaceMargin] = insertion_error(d);
  // The object's initial position as the fork keeps it (obj_init_pos): the placed body origin,
  // at the layout's height (0.02; the peg then settles 5 mm onto the table).
  const Vec3 c = peg_center(d);
  memo.v[kObjInit] = c[0];
  memo.v[kObjInit + 1] = c[1];
  memo.v[kObjInit + 2] = info().objects[0].narrow.lo[2];
  const Vec3 tcp = robot.tcp(d);
  for (int k = 0; k < 3; ++k) memo.v[kTcpInit + k] = tcp[k];
  memo.phase = kAbove;
}

float PegTask::reward(const mjModel*, const mjData* d, const Robot& robot,
                      const EpisodeMemo& memo) const {
  // sawyer_peg_insertion_side_v2.py compute_reward, term by term:
  //   in_place = hamacher(tolerance(err, (0, 0.07), margin), collision_boxes)
  //   grasped  = caging reward (high density) of peg_grasp, or 1 once lifted
  //   lifted   = |tcp - peg_grasp| < 0.08, opening > 0, peg_grasp 1 cm above obj_init's z
  //   reward   = hamacher(grasped, in_place) (+ 1 + 5 in_place if lifted) (+ 0.01 near_peg, hard)
  //   10 at success.
  const Vec3 tcp = robot.tcp(d), obj = peg_grasp(d);
  const Vec3 obj_init = memo_vec(memo, kObjInit), tcp_init = memo_vec(memo, kTcpInit);
  const double tcp_to_obj = distance(tcp, obj);
  const double err = insertion_error(d);
  const double in_place =
      hamacher(tolerance(err, 0, kSuccessRadius, memo.v[kInPlaceMargin]), collision_boxes(d));

  CagingInputs cage;
  cage.left_pad = robot.left_pad(d);
  cage.right_pad = robot.right_pad(d);
  cage.tcp = tcp;
  cage.obj = obj;
  cage.obj_init = obj_init;
  cage.tcp_init = tcp_init;
  cage.gripper_action = d->ctrl[robot.finger_ctrl[0]];
  double grasped = gripper_caging_reward(cage, kPegCaging);
  const bool lifted = tcp_to_obj < 0.08 && robot.opening(d) > 0 && obj[2] - 0.01 > obj_init[2];
  if (lifted) grasped = 1.0;
  double r = hamacher(grasped, in_place);
  if (lifted) r += 1.0 + 5.0 * in_place;
  if (near_peg_term_) {
    // The fork's margin is the distance from the *current* grasp point to the initial tcp.
    r += 0.01 * tolerance(tcp_to_obj, 0, 0.1, distance(obj, tcp_init));
  }
  // Before success r <= 1 + 6 in_place (+ 0.01) < 7.01, so top_band never clips it. At success the
  // fork's hard variant gives 10 + 0.01 near_peg; we give 10 (the project's "10 iff success").
  return top_band(r, err <= kSuccessRadius);
}

bool PegTask::success(const mjModel*, const mjData* d, const Robot&) const {
  return insertion_error(d) <= kSuccessRadius;
}

void PegTask::expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo& memo,
                     float* action) const {
  const TaskInfo& info = this->info();
  const bool has_yaw = info.action_dim == 5;
  const Vec3 tcp = robot.tcp(d), c = peg_grasp(d), h = peg_head(d), g = hole(d);
  const double hand_yaw = body_yaw(d, robot.hand_body);
  const double heading = peg_heading(d);
  // Before the grasp the fingers must close across the peg: hand yaw = heading (mod pi), the
  // nearer of the two. Once held, turning the hand turns the peg: bring the heading to 0.
  double yaw_err = 0;
  if (memo.phase <= kDescend) {
    yaw_err = wrap_angle(heading - hand_yaw);
    if (yaw_err > M_PI / 2) yaw_err -= M_PI;
    if (yaw_err < -M_PI / 2) yaw_err += M_PI;
  } else {
    yaw_err = wrap_angle(-heading);
  }
  // With a 4-D action the yaw is never steered: the peg's small wobble must not block a stage.
  const auto yaw_ok = [&](double tol) { return !has_yaw || std::abs(yaw_err) < tol; };
  const auto next = [&](int phase) {
    memo.phase = phase;
    memo.v[kStageSteps] = 0;
  };
  memo.v[kStageSteps] += 1;
  const double steps = memo.v[kStageSteps];
  const Vec3 centre = peg_center(d);
  const double grasp_z = centre[2] - 0.005;
  float grip = -1.0f;
  switch (memo.phase) {
    case kAbove: {
      move_towards(action, tcp, {c[0], c[1], centre[2] + 0.07});
      if (distance_xy(tcp, c) < 0.008 && yaw_ok(0.03)) next(kDescend);
      break;
    }
    case kDescend: {
      move_towards(action, tcp, {c[0], c[1], grasp_z});
      // The hand box's floor stops the hand a little above grasp_z. Beyond the arm's reach (the
      // far side, envs::Workspace) it stops higher, with the pads above the peg: then drag the peg
      // nearer first.
      if (tcp[2] < grasp_z + 0.006) next(kClose);
      if (steps > 30) next(tcp[2] < centre[2] + 0.006 ? kClose : kDrag);
      break;
    }
    case kDrag: {
      // Fingertips closed together press on the peg's top and pull it towards the robot (-y);
      // then start over.
      grip = 1.0f;
      move_towards(action, tcp, {c[0], c[1] - 0.1, centre[2] - 0.02});
      if (steps >= 20) next(kAbove);
      break;
    }
    case kClose: {
      move_towards(action, tcp, {c[0], c[1], grasp_z});
      grip = 1.0f;
      if (steps >= 10) next(kLift);
      break;
    }
    case kLift: {
      grip = 1.0f;
      move_towards(action, tcp, {tcp[0], tcp[1], tcp[2] + g[2] - h[2] + 0.01});
      if (h[2] > g[2] - 0.02) next(kAlign);
      break;
    }
    case kAlign:
    case kInsert: {
      // Move the held peg so that its head goes to a point in front of the hole, then into it.
      grip = 1.0f;
      const double depth = memo.phase == kAlign ? 0.12 : -0.025;
      const Vec3 to = {g[0] + depth, g[1], g[2]};
      move_towards(action, h, to, 20.0);
      const double lateral = std::hypot(h[1] - g[1], h[2] - g[2]);
      if (memo.phase == kAlign) {
        if (distance(h, to) < 0.01 && yaw_ok(0.03)) next(kInsert);
      } else {
        // Slow down the push when off-centre, so the y-z correction catches up.
        if (lateral > 0.01) action[0] *= 0.3f;
      }
      break;
    }
    default: break;
  }
  if (has_yaw) action[3] = static_cast<float>(std::clamp(10.0 * yaw_err, -1.0, 1.0));
  action[info.action_dim - 1] = grip;
}

}  // namespace hands::envs
