// handle-press-side (Meta-World v2 "handle-press-side-v2"): press the handle sticking out of the
// housing's side down its vertical slide. Layout: pos[0] = the housing's bottom centre, narrow
// (-0.35, 0.55)-(-0.15, 0.65), wide (-0.55, 0.4)-(-0.15, 0.8). Success: the top of the grip
// ("grip", the fork's handleStart) within 0.02 of the pressed-down target in z.
#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

constexpr double kTargetRadius = 0.02;
constexpr double kShapedScale = 0.95;  // keeps the shaped part at most 9.5 (see shaped_reward)

class HandlePressSide final : public Task {
 public:
  HandlePressSide() : Task(make_info()) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "handle-press-side";
    t.asset = "handle_press_side.xml";
    t.observability = Observability::High;
    t.hand_init = {0.15, 0.6, 0.2};
    t.objects = {{"handle", {{-0.35, 0.55, -0.001}, {-0.15, 0.65, 0.001}},
                  {{-0.55, 0.4, -0.001}, {-0.15, 0.8, 0.001}}}};
    return t;
  }

  void bind(const mjModel* m) override {
    base_mocap_ = require_mocap(m, "handlebase");
    grip_site_ = require(m, mjOBJ_SITE, "grip");
    target_site_ = require(m, mjOBJ_SITE, "press_target");
    slide_joint_ = require(m, mjOBJ_JOINT, "handle_slide");
  }

  void place(const mjModel* m, mjData* d, const Layout& layout) const override {
    set_mocap_pos(d, base_mocap_, layout.pos[0]);
    // The fork starts the handle 1 mm below its top stop.
    d->qpos[m->jnt_qposadr[slide_joint_]] = -0.001;
    d->qvel[m->jnt_dofadr[slide_joint_]] = 0;
  }

  void begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override {
    // The fork's margins subtract the target radius, so each term starts at 0.1.
    memo.v[0] = std::abs(distance(robot.tcp(d), grip(d)) - kTargetRadius);  // reach margin
    memo.v[1] = std::abs(height_to_go(d) - kTargetRadius);                  // press margin
    memo.phase = 0;
  }

  // The fork's reward (sawyer_handle_press_side_v2.py compute_reward): 10 * hamacher(reach,
  // in_place) with reach = tolerance(|tcp - handleStart|, (0, 0.02)) and in_place =
  // tolerance(|handleStart_z - goalPress_z|, (0, 0.02)), 10 at success. The fork's shaped part
  // tends to 10 as the press nears success (above 9.5 for the last 6 mm, where the expert spends
  // ~40% of its steps before success), so instead of letting top_band clip it at 9.5 we scale it
  // by 0.95: the same ordering of states as the fork, 10 exactly at success.
  double shaped_reward(const mjData* d, const Robot& robot, const EpisodeMemo& memo) const {
    const double reach = tolerance(distance(robot.tcp(d), grip(d)), 0, kTargetRadius, memo.v[0]);
    const double pressed = tolerance(height_to_go(d), 0, kTargetRadius, memo.v[1]);
    return kShapedScale * 10.0 * hamacher(reach, pressed);
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    return top_band(shaped_reward(d, robot, memo), height_to_go(d) <= kTargetRadius);
  }

  bool success(const mjModel*, const mjData* d, const Robot&) const override {
    return height_to_go(d) <= kTargetRadius;
  }

  void expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo& memo,
              float* action) const override {
    // Close the fist, hover 5 cm over the knob, then push down through the stop, following the
    // knob's arc in x.
    const Vec3 tcp = robot.tcp(d), g = grip(d);
    const Vec3 above = {g[0], g[1], g[2] + 0.05};
    if (memo.phase == 0 && distance(tcp, above) < 0.015) memo.phase = 1;
    if (memo.phase == 0) {
      move_towards(action, tcp, above);
    } else {
      move_towards(action, tcp, {g[0], g[1], site_pos(d, target_site_)[2] - 0.02});
    }
    action[3] = 1.0f;
  }

 private:
  Vec3 grip(const mjData* d) const { return site_pos(d, grip_site_); }
  double height_to_go(const mjData* d) const {
    return std::abs(site_pos(d, grip_site_)[2] - site_pos(d, target_site_)[2]);
  }
  int base_mocap_ = -1, grip_site_ = -1, target_site_ = -1, slide_joint_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_handle_press_side() { return std::make_unique<HandlePressSide>(); }

}  // namespace hands::envs
