// Small helpers the task files share: positions from mjData, the reward's top band, yaw.
#pragma once
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"
#include "envs/task.hpp"

namespace hands::envs {

inline Vec3 body_pos(const mjData* d, int body) {
  const mjtNum* p = d->xpos + 3 * body;
  return {p[0], p[1], p[2]};
}

inline Vec3 site_pos(const mjData* d, int site) {
  const mjtNum* p = d->site_xpos + 3 * site;
  return {p[0], p[1], p[2]};
}

inline double distance_xy(const Vec3& a, const Vec3& b) { return std::hypot(a[0] - b[0], a[1] - b[1]); }

// Every task's reward is 10 exactly when its success test holds; the shaped part stays below
// kShapedCap, so "reward >= 9.9" and "success" are one and the same test.
constexpr double kShapedCap = 9.5;
inline float top_band(double shaped, bool success) {
  return static_cast<float>(success ? 10.0 : std::clamp(shaped, 0.0, kShapedCap));
}

// Yaw of a body about world z, from its orientation (xquat).
inline double body_yaw(const mjData* d, int body) {
  const mjtNum* q = d->xquat + 4 * body;
  return std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

// Wraps an angle to (-pi, pi].
inline double wrap_angle(double a) { return std::remainder(a, 2.0 * M_PI); }

inline int require(const mjModel* m, mjtObj type, const char* name) {
  const int id = mj_name2id(m, type, name);
  if (id < 0) throw Error(std::string("task model has no '") + name + "'");
  return id;
}

inline int require_mocap(const mjModel* m, const char* body) {
  const int mocap = m->body_mocapid[require(m, mjOBJ_BODY, body)];
  if (mocap < 0) throw Error(std::string("body '") + body + "' is not a mocap body");
  return mocap;
}

inline void set_mocap_pos(mjData* d, int mocap, const Vec3& p) {
  for (int k = 0; k < 3; ++k) d->mocap_pos[3 * mocap + k] = p[k];
}

// Puts a free-jointed body at p with yaw `yaw` about z, at rest.
inline void set_free_pose(const mjModel* m, mjData* d, int joint, const Vec3& p, double yaw = 0) {
  mjtNum* q = d->qpos + m->jnt_qposadr[joint];
  for (int k = 0; k < 3; ++k) q[k] = p[k];
  q[3] = std::cos(0.5 * yaw);
  q[4] = 0;
  q[5] = 0;
  q[6] = std::sin(0.5 * yaw);
  mjtNum* v = d->qvel + m->jnt_dofadr[joint];
  for (int k = 0; k < 6; ++k) v[k] = 0;
}

}  // namespace hands::envs
