#include "envs/task.hpp"

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/error.hpp"
#include "envs/reward.hpp"

namespace hands::envs {

const char* to_string(Observability o) {
  switch (o) {
    case Observability::High: return "high";
    case Observability::Moderate: return "moderate";
    case Observability::Low: return "low";
  }
  return "?";
}

const char* to_string(Split s) { return s == Split::Train ? "train" : "test"; }

Vec3 Box3::sample(Rng& rng) const {
  return {rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), rng.uniform(lo[2], hi[2])};
}

namespace {
int require_id(const mjModel* m, mjtObj type, const char* name) {
  const int id = mj_name2id(m, type, name);
  if (id < 0) throw Error(std::string("model has no '") + name + "'");
  return id;
}
}  // namespace

void Robot::bind(const mjModel* m) {
  hand_body = require_id(m, mjOBJ_BODY, "hand");
  const int mocap_body = require_id(m, mjOBJ_BODY, "mocap");
  mocap = m->body_mocapid[mocap_body];
  right_tip = require_id(m, mjOBJ_SITE, "right_fingertip");
  left_tip = require_id(m, mjOBJ_SITE, "left_fingertip");
  right_pad_geom = require_id(m, mjOBJ_GEOM, "rightpad_geom");
  left_pad_geom = require_id(m, mjOBJ_GEOM, "leftpad_geom");
  const char* joints[9] = {"right_j0", "right_j1", "right_j2", "right_j3", "right_j4",
                           "right_j5", "right_j6", "r_close",  "l_close"};
  for (int i = 0; i < 9; ++i) {
    const int j = require_id(m, mjOBJ_JOINT, joints[i]);
    arm_qpos[i] = m->jnt_qposadr[j];
    arm_dof[i] = m->jnt_dofadr[j];
  }
  finger_ctrl[0] = require_id(m, mjOBJ_ACTUATOR, "r_close");
  finger_ctrl[1] = require_id(m, mjOBJ_ACTUATOR, "l_close");
}

Vec3 Robot::hand(const mjData* d) const {
  const mjtNum* p = d->xpos + 3 * hand_body;
  return {p[0], p[1], p[2]};
}

Vec3 Robot::right_pad(const mjData* d) const {
  const mjtNum* p = d->geom_xpos + 3 * right_pad_geom;
  return {p[0], p[1], p[2]};
}

Vec3 Robot::left_pad(const mjData* d) const {
  const mjtNum* p = d->geom_xpos + 3 * left_pad_geom;
  return {p[0], p[1], p[2]};
}

Vec3 Robot::tcp(const mjData* d) const {
  const mjtNum* r = d->site_xpos + 3 * right_tip;
  const mjtNum* l = d->site_xpos + 3 * left_tip;
  return {0.5 * (r[0] + l[0]), 0.5 * (r[1] + l[1]), 0.5 * (r[2] + l[2])};
}

double Robot::opening(const mjData* d) const {
  const mjtNum* r = d->site_xpos + 3 * right_tip;
  const mjtNum* l = d->site_xpos + 3 * left_tip;
  return std::clamp(distance({r[0], r[1], r[2]}, {l[0], l[1], l[2]}) / 0.1, 0.0, 1.0);
}

namespace {
// A point relative to the workspace's tube: its azimuth about the axis (as a unit xy vector), and
// its offset (u, v) from the tube's centre in that azimuth's half plane.
struct TubeCoords {
  double cx, cy, u, v;
};
TubeCoords tube_coords(const Workspace& w, const Vec3& p) {
  const double dx = p[0], dy = p[1] - w.axis_y;
  const double rho = std::hypot(dx, dy);
  const double cx = rho > 0 ? dx / rho : 1.0, cy = rho > 0 ? dy / rho : 0.0;
  return {cx, cy, rho - w.tube_rho, p[2] - w.tube_z};
}
Vec3 from_tube(const Workspace& w, const TubeCoords& t) {
  const double rho = w.tube_rho + t.u;
  return {t.cx * rho, w.axis_y + t.cy * rho, w.tube_z + t.v};
}
}  // namespace

// Only the far side is bounded (u > 0): the reference's limit is on reaching out, not in.
Vec3 Workspace::reachable(const Vec3& commanded) const {
  TubeCoords t = tube_coords(*this, commanded);
  const double n = std::hypot(t.u, t.v);
  if (t.u <= 0 || n <= tube_radius) return commanded;
  const double s = (tube_radius + give * (n - tube_radius)) / n;
  t.u *= s;
  t.v *= s;
  return from_tube(*this, t);
}

// reachable() moves a point along the line through the tube's centre, so the inverse scales it
// back along the same line.
Vec3 Workspace::commanded(const Vec3& target) const {
  TubeCoords t = tube_coords(*this, target);
  const double n = std::hypot(t.u, t.v);
  if (t.u <= 0 || n <= tube_radius) return target;
  const double s = (tube_radius + (n - tube_radius) / give) / n;
  t.u *= s;
  t.v *= s;
  return from_tube(*this, t);
}

Layout Task::sample_layout(Rng& rng, Split split) const {
  Layout layout;
  const auto& objs = info_.objects;
  if (split == Split::Train) {
    for (size_t i = 0; i < objs.size(); ++i) layout.pos[i] = objs[i].narrow.sample(rng);
    return layout;
  }
  // Test: resample the whole layout until no object lies in its narrow box.
  for (int attempt = 0; attempt < 100000; ++attempt) {
    bool any_inside = false;
    for (size_t i = 0; i < objs.size(); ++i) {
      layout.pos[i] = objs[i].wide.sample(rng);
      any_inside = any_inside || objs[i].narrow.contains_xy(layout.pos[i]);
    }
    if (!any_inside) return layout;
  }
  throw Error(info_.name + ": could not draw a test layout outside the narrow boxes");
}

Layout Task::sample_layout(Rng& rng, Split split, const std::string& shift) const {
  if (!shift.empty()) {
    throw ArgError("shift", info_.name + " has no distribution shifts (got '" + shift + "')");
  }
  return sample_layout(rng, split);
}

std::vector<Distribution> Task::eval_distributions(const std::string& shift) const {
  if (!shift.empty()) {
    throw ArgError("shift", info_.name + " has no distribution shifts (got '" + shift + "')");
  }
  return {{"train", Split::Train, "", false}, {"test", Split::Test, "", true}};
}

void Task::proprio(const mjModel*, const mjData* d, const Robot& robot, float* p) const {
  // The hand body's position, as the reference reports it (4.5 cm above the tcp).
  const Vec3 hand = robot.hand(d);
  p[0] = static_cast<float>(hand[0]);
  p[1] = static_cast<float>(hand[1]);
  p[2] = static_cast<float>(hand[2]);
  p[3] = static_cast<float>(robot.opening(d));
  if (info_.proprio_dim >= 8) {
    const mjtNum* q = d->xquat + 4 * robot.hand_body;
    for (int k = 0; k < 4; ++k) p[4 + k] = static_cast<float>(q[k]);
  }
}

bool Task::in_narrow(const Layout& layout) const {
  for (size_t i = 0; i < info_.objects.size(); ++i) {
    if (!info_.objects[i].narrow.contains_xy(layout.pos[i])) return false;
  }
  return true;
}

std::string asset_dir() {
  if (const char* env = std::getenv("HANDS_ASSETS")) return env;
  return HANDS_ASSET_DIR;
}

mjModel* load_model(const TaskInfo& info) {
  const std::string path = (std::filesystem::path(asset_dir()) / info.asset).string();
  char error[1024] = {0};
  mjModel* m = mj_loadXML(path.c_str(), nullptr, error, sizeof(error));
  if (!m) throw Error(path + ": " + error);
  // The rotation variants (yaw in the action) see through the authors' rotate_gripper wrist
  // camera, fixed to the hand, so it turns with the gripper; every other task keeps the track
  // camera of their master branch, which never rotates (FACTS.md section 2).
  if (info.action_dim == 5) {
    const int h = mj_name2id(m, mjOBJ_CAMERA, "h"), turning = mj_name2id(m, mjOBJ_CAMERA, "h_turning");
    if (h < 0 || turning < 0 || m->cam_bodyid[h] != m->cam_bodyid[turning]) {
      mj_deleteModel(m);
      throw Error(path + ": needs cameras 'h' and 'h_turning' on one body");
    }
    m->cam_mode[h] = m->cam_mode[turning];
    m->cam_fovy[h] = m->cam_fovy[turning];
    m->cam_ipd[h] = m->cam_ipd[turning];
    for (int k = 0; k < 3; ++k) {
      m->cam_pos[3 * h + k] = m->cam_pos[3 * turning + k];
      m->cam_pos0[3 * h + k] = m->cam_pos0[3 * turning + k];
      m->cam_poscom0[3 * h + k] = m->cam_poscom0[3 * turning + k];
    }
    for (int k = 0; k < 4; ++k) m->cam_quat[4 * h + k] = m->cam_quat[4 * turning + k];
    for (int k = 0; k < 9; ++k) m->cam_mat0[9 * h + k] = m->cam_mat0[9 * turning + k];
  }
  return m;
}

mjModel* load_model(const Task& task) {
  mjModel* m = load_model(task.info());
  try {
    task.prepare_model(m);
  } catch (...) {
    mj_deleteModel(m);
    throw;
  }
  return m;
}

std::vector<Layout> fixed_layouts(const Task& task, Split split, int count, const std::string& shift,
                                  uint64_t first) {
  // A stream id of its own keeps these apart from every env's stream.
  constexpr uint64_t kFixedLayoutStream = 0x4c41594f5554ull;  // "LAYOUT"
  std::vector<Layout> out;
  for (int i = 0; i < count; ++i) {
    Rng rng(first + static_cast<uint64_t>(i), kFixedLayoutStream);
    out.push_back(task.sample_layout(rng, split, shift));
  }
  return out;
}

std::vector<Layout> fresh_eval_layouts(const Task& task, Split split, int count, const std::string& shift,
                                       uint64_t seed, int64_t eval) {
  // Streams of their own ("EVAL" << 40, then 20 bits of episode under the evaluation index),
  // apart from every env's stream (its small index) and from the fixed layouts'.
  constexpr uint64_t kEvalLayoutStream = 0x4556414cull << 40;
  constexpr int kMaxEpisodes = 1 << 20;
  if (count < 1 || count > kMaxEpisodes) throw ArgError("eval_episodes", "must be in [1, 1048576]");
  if (eval < 0 || eval >= (int64_t{1} << 20)) throw Error("evaluation index out of range");
  std::vector<Layout> out;
  for (int i = 0; i < count; ++i) {
    Rng rng(seed, kEvalLayoutStream + (static_cast<uint64_t>(eval) << 20) + static_cast<uint64_t>(i));
    out.push_back(task.sample_eval_layout(rng, split, shift, eval * count + i));
  }
  return out;
}

std::vector<Layout> eval_layouts(const Task& task, Split split, int count, const std::string& shift, uint64_t seed,
                                 int64_t eval, uint64_t first_fixed) {
  return task.fresh_eval() ? fresh_eval_layouts(task, split, count, shift, seed, eval)
                           : fixed_layouts(task, split, count, shift, first_fixed);
}

Distribution validation_distribution() {
  Distribution d{"validation", Split::Test, "", false};
  d.first_layout = kValidationFirstLayout;
  return d;
}

}  // namespace hands::envs
