// button-press (Meta-World v2 "button-press-v2"): push the red button into its housing.
// Layout: the housing's origin (the fork's "box" body), narrow (-0.2, 0.85)-(0, 0.9), wide
// (-0.4, 0.75)-(0.2, 0.9), z = 0.115; the button's face sits 0.1935 in front of it (-y).
// Success: the button point (0.193 in front of the button body, as the fork) within 0.02 of the
// hole target (0.10 in front of the layout point) in y, i.e. 0.073 of travel.
#include "envs/tasks/tasks.hpp"

#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessDistance = 0.02;  // button point within 2 cm of the hole target (y)
constexpr double kNearButton = 0.05;       // the fork's "near" band and its gate on the press term
constexpr double kPressedBand = 0.005;

class ButtonPress final : public Task {
 public:
  ButtonPress() : Task(make_info()) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "button-press";
    t.asset = "button_press.xml";
    t.observability = Observability::High;
    t.hand_init = {-0.1, 0.4, 0.2};
    t.objects = {{"button", {{-0.2, 0.85, 0.115}, {0.0, 0.9, 0.115}},
                  {{-0.4, 0.75, 0.115}, {0.2, 0.9, 0.115}}}};
    return t;
  }

  void bind(const mjModel* m) override {
    box_mocap_ = require_mocap(m, "buttonbox");
    face_site_ = require(m, mjOBJ_SITE, "button_face");
    start_site_ = require(m, mjOBJ_SITE, "button_start");
    hole_site_ = require(m, mjOBJ_SITE, "hole");
  }

  void place(const mjModel*, mjData* d, const Layout& layout) const override {
    set_mocap_pos(d, box_mocap_, layout.pos[0]);
  }

  void begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override {
    const Vec3 tcp = robot.tcp(d);
    for (int k = 0; k < 3; ++k) memo.v[k] = tcp[k];  // init_tcp
    // The press margin: the rest face's distance to the hole (0.0935), from the fixed site.
    memo.v[3] = std::abs(site_pos(d, hole_site_)[1] - site_pos(d, start_site_)[1]);
    memo.phase = 0;
  }

  // The fork's reward (sawyer_button_press_v2.py compute_reward):
  //   2 * hamacher(tcp_closed, near) + (tcp within 0.05 of the button ? 8 * pressed : 0),
  // where tcp_closed = max(opening, 0) is, despite its name, the gripper's opening (1 = open),
  // near = tolerance(|tcp - button|, (0, 0.05), margin |button - init_tcp|) with the button read
  // now, pressed = tolerance(|hole_y - button_y|, (0, 0.005), margin 0.0935). The fork gives no
  // success bonus (its reward peaks at ~9.9 when the button is fully in); ours is 10 exactly at
  // success and the shaped part is capped at 9.5 (tasks/common.hpp top_band).
  double shaped_reward(const mjData* d, const Robot& robot, const EpisodeMemo& memo) const {
    const Vec3 tcp = robot.tcp(d), b = button(d);
    const Vec3 init_tcp = {memo.v[0], memo.v[1], memo.v[2]};
    const double tcp_to_button = distance(b, tcp);
    const double tcp_closed = std::max(robot.opening(d), 0.0);
    const double near = tolerance(tcp_to_button, 0, kNearButton, distance(b, init_tcp));
    const double pressed = tolerance(to_hole(d), 0, kPressedBand, memo.v[3]);
    double r = 2.0 * hamacher(tcp_closed, near);
    if (tcp_to_button <= kNearButton) r += 8.0 * pressed;
    return r;
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    return top_band(shaped_reward(d, robot, memo), to_hole(d) <= kSuccessDistance);
  }

  bool success(const mjModel*, const mjData* d, const Robot&) const override {
    return to_hole(d) <= kSuccessDistance;
  }

  void expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo& memo,
              float* action) const override {
    // Close the fist, line it up 6 cm in front of the button, then push along +y.
    const Vec3 tcp = robot.tcp(d), b = button(d);
    const Vec3 in_front = {b[0], b[1] - 0.06, b[2]};
    const double lateral = std::hypot(tcp[0] - b[0], tcp[2] - b[2]);
    if (memo.phase == 0 && lateral < 0.01 && std::abs(tcp[1] - in_front[1]) < 0.02) memo.phase = 1;
    if (memo.phase == 0) {
      move_towards(action, tcp, in_front);
    } else {
      move_towards(action, tcp, {b[0], hole(d)[1] + 0.03, b[2]});
    }
    action[3] = 1.0f;
  }

 private:
  Vec3 button(const mjData* d) const { return site_pos(d, face_site_); }
  Vec3 hole(const mjData* d) const { return site_pos(d, hole_site_); }
  double to_hole(const mjData* d) const { return std::abs(hole(d)[1] - button(d)[1]); }
  int box_mocap_ = -1, face_site_ = -1, start_site_ = -1, hole_site_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_button_press() { return std::make_unique<ButtonPress>(); }

}  // namespace hands::envs
