#include "envs/tasks/peg.hpp"

#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessRadius = 0.07;
// The expert's stages (EpisodeMemo::phase); memo.v[3] counts agent steps in kClose.
enum Phase { kAbove = 0, kDescend, kClose, kLift, kAlign, kInsert };

}  // namespace

void PegTask::bind(const mjModel* m) {
  peg_body_ = require(m, mjOBJ_BODY, "peg");
  peg_joint_ = require(m, mjOBJ_JOINT, "peg_free");
  head_site_ = require(m, mjOBJ_SITE, "peg_head");
  tail_site_ = require(m, mjOBJ_SITE, "peg_tail");
  box_mocap_ = require_mocap(m, "box");
  hole_site_ = require(m, mjOBJ_SITE, "hole");
}

void PegTask::place(const mjModel* m, mjData* d, const Layout& layout) const {
  set_free_pose(m, d, peg_joint_, layout.pos[0], peg_yaw_);
  set_mocap_pos(d, box_mocap_, layout.pos[1]);
}

Vec3 PegTask::peg_head(const mjData* d) const { return site_pos(d, head_site_); }
Vec3 PegTask::hole(const mjData* d) const { return site_pos(d, hole_site_); }

Vec3 PegTask::peg_center(const mjData* d) const {
  const Vec3 h = site_pos(d, head_site_), t = site_pos(d, tail_site_);
  return {0.5 * (h[0] + t[0]), 0.5 * (h[1] + t[1]), 0.5 * (h[2] + t[2])};
}

double PegTask::peg_heading(const mjData* d) const {
  const Vec3 h = site_pos(d, head_site_), t = site_pos(d, tail_site_);
  return std::atan2(t[1] - h[1], t[0] - h[0]);
}

double PegTask::insertion_error(const mjData* d) const {
  const Vec3 h = peg_head(d), g = hole(d);
  const double dx = h[0] - g[0], dy = 2.0 * (h[1] - g[1]), dz = 2.0 * (h[2] - g[2]);
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

void PegTask::begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                            EpisodeMemo& memo) const {
  memo.v.fill(0);
  memo.v[0] = distance(robot.tcp(d), peg_center(d));  // reach margin
  memo.v[1] = insertion_error(d);                     // in-place margin
  memo.v[2] = peg_center(d)[2];                       // the peg's resting height
  memo.phase = kAbove;
}

float PegTask::reward(const mjModel*, const mjData* d, const Robot& robot,
                      const EpisodeMemo& memo) const {
  // Reach the peg (1), close on it (1), lift it (1), then 6 for the head's way into the hole.
  const Vec3 tcp = robot.tcp(d), c = peg_center(d);
  const double tcp_to_peg = distance(tcp, c);
  const double reach = tolerance(tcp_to_peg, 0, 0.02, memo.v[0]);
  const double closed = tcp_to_peg < 0.04 ? 1.0 - robot.opening(d) : 0.0;
  const bool lifted = tcp_to_peg < 0.04 && robot.opening(d) < 0.6 && c[2] > memo.v[2] + 0.02;
  const double err = insertion_error(d);
  double r = reach + closed;
  if (lifted) r += 1.0 + 6.0 * tolerance(err, 0, kSuccessRadius, memo.v[1]);
  return top_band(r, err <= kSuccessRadius);
}

bool PegTask::success(const mjModel*, const mjData* d, const Robot&) const {
  return insertion_error(d) <= kSuccessRadius;
}

void PegTask::expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo& memo,
                     float* action) const {
  const TaskInfo& info = this->info();
  const bool has_yaw = info.action_dim == 5;
  const Vec3 tcp = robot.tcp(d), c = peg_center(d), h = peg_head(d), g = hole(d);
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
  const double grasp_z = c[2] - 0.01;  // below the hand box's floor: the floor stops the hand
  const double low_tcp = info.hand_low[2] - 0.02;
  float grip = -1.0f;
  switch (memo.phase) {
    case kAbove: {
      move_towards(action, tcp, {c[0], c[1], c[2] + 0.08});
      if (distance_xy(tcp, c) < 0.008 && yaw_ok(0.03)) memo.phase = kDescend;
      break;
    }
    case kDescend: {
      move_towards(action, tcp, {c[0], c[1], grasp_z});
      if (tcp[2] < std::max(grasp_z, low_tcp) + 0.006) memo.phase = kClose;
      break;
    }
    case kClose: {
      move_towards(action, tcp, {c[0], c[1], grasp_z});
      grip = 1.0f;
      memo.v[3] += 1;
      if (memo.v[3] >= 8) memo.phase = kLift;
      break;
    }
    case kLift: {
      grip = 1.0f;
      move_towards(action, tcp, {tcp[0], tcp[1], g[2] + 0.01});
      if (c[2] > g[2] - 0.03) memo.phase = kAlign;
      break;
    }
    case kAlign:
    case kInsert: {
      // Move the held peg so that its head goes to a point in front of the hole, then into it.
      grip = 1.0f;
      const double depth = memo.phase == kAlign ? 0.12 : -0.025;
      const Vec3 to = {g[0] + depth, g[1], g[2]};
      const Vec3 from = h;
      move_towards(action, from, to, 20.0);
      const double lateral = std::hypot(h[1] - g[1], h[2] - g[2]);
      if (memo.phase == kAlign) {
        if (distance(h, to) < 0.01 && yaw_ok(0.03)) memo.phase = kInsert;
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
