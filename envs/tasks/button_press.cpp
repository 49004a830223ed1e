// button-press (Meta-World v2 "button-press-v2"): push the red button into its housing.
// Layout: the button's rest position (front face centre), narrow (-0.2, 0.85)-(0, 0.9), wide
// (-0.4, 0.75)-(0.2, 0.9), z = 0.115. Success: the button is within 0.02 of the hole target in y.
#include "envs/tasks/tasks.hpp"

#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessDistance = 0.02;  // button within 2 cm of the hole target (y)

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
    box_mocap_ = m->body_mocapid[mj_name2id(m, mjOBJ_BODY, "buttonbox")];
    button_body_ = mj_name2id(m, mjOBJ_BODY, "button");
    hole_site_ = mj_name2id(m, mjOBJ_SITE, "hole");
  }

  void place(const mjModel*, mjData* d, const Layout& layout) const override {
    for (int i = 0; i < 3; ++i) d->mocap_pos[3 * box_mocap_ + i] = layout.pos[0][i];
  }

  void begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override {
    memo.v[0] = distance(button(d), robot.tcp(d));   // initial tcp-to-button distance
    memo.v[1] = std::abs(hole(d)[1] - button(d)[1]);  // initial button-to-target distance
    memo.phase = 0;
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    const double tcp_to_button = distance(button(d), robot.tcp(d));
    const double button_to_hole = std::abs(hole(d)[1] - button(d)[1]);
    const double closed = 1.0 - robot.opening(d);
    const double near = tolerance(tcp_to_button, 0, 0.01, memo.v[0]);
    const double pressed = tolerance(button_to_hole, 0, 0.005, memo.v[1]);
    double r = 2.0 * hamacher(closed, near);
    if (tcp_to_button <= 0.05) r += 8.0 * pressed;
    return top_band(r, button_to_hole <= kSuccessDistance);
  }

  bool success(const mjModel*, const mjData* d, const Robot&) const override {
    return std::abs(hole(d)[1] - button(d)[1]) <= kSuccessDistance;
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
  Vec3 button(const mjData* d) const {
    const mjtNum* p = d->xpos + 3 * button_body_;
    return {p[0], p[1], p[2]};
  }
  Vec3 hole(const mjData* d) const {
    const mjtNum* p = d->site_xpos + 3 * hole_site_;
    return {p[0], p[1], p[2]};
  }
  int box_mocap_ = -1, button_body_ = -1, hole_site_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_button_press() { return std::make_unique<ButtonPress>(); }

}  // namespace hands::envs
