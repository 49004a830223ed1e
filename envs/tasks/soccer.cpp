// soccer (Meta-World v2 "soccer-v2"): push the ball into the goal. Layout: pos[0] = ball, narrow
// (-0.2, 0.6)-(0, 0.7), wide (-0.3, 0.6)-(0.1, 0.7), z 0.03; pos[1] = goal, narrow (-0.2, 0.8)-
// (0, 0.9), wide (-0.3, 0.8)-(0.1, 0.9), z 0; ball and goal at least 0.15 apart in x-y.
// Success: |ball - goal| <= 0.07.
#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessRadius = 0.07;
constexpr double kBallRadius = 0.03;

class Soccer final : public Task {
 public:
  static constexpr double kMinBallGoal = 0.15;

  Soccer() : Task(make_info()) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "soccer";
    t.asset = "soccer.xml";
    t.observability = Observability::Moderate;
    t.hand_init = {-0.1, 0.5, 0.2};
    t.objects = {{"ball", {{-0.2, 0.6, 0.03}, {0.0, 0.7, 0.03}}, {{-0.3, 0.6, 0.03}, {0.1, 0.7, 0.03}}},
                 {"goal", {{-0.2, 0.8, 0.0}, {0.0, 0.9, 0.0}}, {{-0.3, 0.8, 0.0}, {0.1, 0.9, 0.0}}}};
    t.notes = "ball and goal at least 0.15 apart (x-y)";
    return t;
  }

  void bind(const mjModel* m) override {
    ball_body_ = require(m, mjOBJ_BODY, "ball");
    ball_joint_ = require(m, mjOBJ_JOINT, "ball_free");
    goal_mocap_ = require_mocap(m, "goalbox");
    goal_site_ = require(m, mjOBJ_SITE, "goal");
  }

  Layout sample_layout(Rng& rng, Split split) const override {
    for (int attempt = 0; attempt < 10000; ++attempt) {
      const Layout layout = Task::sample_layout(rng, split);
      if (distance_xy(layout.pos[0], layout.pos[1]) >= kMinBallGoal) return layout;
    }
    throw Error("soccer: could not draw a layout with the ball 0.15 from the goal");
  }

  void place(const mjModel* m, mjData* d, const Layout& layout) const override {
    set_free_pose(m, d, ball_joint_, layout.pos[0]);
    set_mocap_pos(d, goal_mocap_, layout.pos[1]);
  }

  void begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override {
    memo.v[0] = distance(robot.tcp(d), ball(d));  // reach margin
    memo.v[1] = distance(ball(d), goal(d));       // in-place margin
    memo.phase = 0;
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    // 3 for having the fist at the ball, 6.5 for the ball's progress towards the goal.
    const double to_goal = distance(ball(d), goal(d));
    const double reach =
        tolerance(distance(robot.tcp(d), ball(d)), 0, kBallRadius + 0.03, memo.v[0]);
    const double in_place = tolerance(to_goal, 0, kSuccessRadius, memo.v[1]);
    return top_band(3.0 * reach + 6.5 * in_place, to_goal <= kSuccessRadius);
  }

  bool success(const mjModel*, const mjData* d, const Robot&) const override {
    return distance(ball(d), goal(d)) <= kSuccessRadius;
  }

  void expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo& memo,
              float* action) const override {
    // Line the fist up behind the ball on the ball-goal line, then push along the line, steering
    // by re-aiming at a point behind the ball every step. Back off and line up again if the ball
    // got away sideways.
    const Vec3 tcp = robot.tcp(d), b = ball(d), g = goal(d);
    const double gx = g[0] - b[0], gy = g[1] + 0.01 - b[1];
    const double len = std::max(std::hypot(gx, gy), 1e-6);
    const double ux = gx / len, uy = gy / len;
    // The fist's offset from the line through the ball along u, and its distance behind it.
    const double rx = tcp[0] - b[0], ry = tcp[1] - b[1];
    const double behind = -(rx * ux + ry * uy);
    const double lateral = std::abs(rx * uy - ry * ux);
    const Vec3 start = {b[0] - 0.07 * ux, b[1] - 0.07 * uy, kBallRadius};
    if (memo.phase == 0 && distance(tcp, start) < 0.012) memo.phase = 1;
    if (memo.phase == 1 && (lateral > 0.025 || behind < 0.0)) memo.phase = 0;
    if (memo.phase == 0) {
      // Come in from above if the fist is not behind the ball yet.
      const bool clear = behind > 0.05 || tcp[2] > 0.08;
      Vec3 to = start;
      if (!clear || distance_xy(tcp, start) > 0.03) to[2] = std::max(start[2], 0.09);
      move_towards(action, tcp, to);
    } else {
      // Aim at a point just behind the ball's far side and keep pushing at moderate speed.
      const Vec3 aim = {b[0] - 0.03 * ux, b[1] - 0.03 * uy, kBallRadius};
      move_towards(action, tcp, aim, 25.0);
      for (int k = 0; k < 3; ++k) action[k] = std::clamp(action[k], -0.5f, 0.5f);
    }
    action[3] = 1.0f;
  }

 private:
  Vec3 ball(const mjData* d) const { return body_pos(d, ball_body_); }
  Vec3 goal(const mjData* d) const { return site_pos(d, goal_site_); }
  int ball_body_ = -1, ball_joint_ = -1, goal_mocap_ = -1, goal_site_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_soccer() { return std::make_unique<Soccer>(); }

}  // namespace hands::envs
