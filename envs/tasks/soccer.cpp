// soccer (Meta-World v2 "soccer-v2"): push the ball into the goal. Layout: pos[0] = ball, narrow
// (-0.2, 0.6)-(0, 0.7), wide (-0.3, 0.6)-(0.1, 0.7), z 0.03; pos[1] = goal, narrow (-0.2, 0.8)-
// (0, 0.9), wide (-0.3, 0.8)-(0.1, 0.9), z 0; ball and goal at least 0.15 apart in x-y.
// Success: |ball - goal| <= 0.07 (the goal point is on the table, the ball's centre 2.6 cm up).
// Reward: the fork's, term by term (see shaped_reward).
#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

constexpr double kSuccessRadius = 0.07;
constexpr double kBallRadius = 0.026;
// The ball's layout height; the fork's obj_init_pos keeps it (the ball settles 4 mm lower).
constexpr double kBallInitZ = 0.03;
// The fork's soccer-specific caging constants (sawyer_soccer_v2.py): it uses half the ball's
// real radius as the caging radius.
constexpr double kCageRadius = 0.013;
constexpr double kPadSuccess = 0.05;
constexpr double kGripSuccess = kCageRadius + 0.01;
constexpr double kXzSuccess = 0.005;
constexpr double kNearBall = 0.1;

// |(a - b) * (3, 1, 1)|: the fork's in-place distance weighs the goal's width axis three times.
double x_scaled(const Vec3& a, const Vec3& b) {
  const double dx = 3.0 * (a[0] - b[0]), dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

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
    // The fork reads the pads' "initial" positions once, when the env is built, with the arm at
    // its model pose (qpos0), not after the reset moved the hand; the caging margins below use
    // them. Reproduced: it widens the y-caging term's tail several times over.
    mjData* d = mj_makeData(m);
    if (!d) throw Error("soccer: mj_makeData failed");
    mj_forward(m, d);
    const int r = require(m, mjOBJ_GEOM, "rightpad_geom"), l = require(m, mjOBJ_GEOM, "leftpad_geom");
    init_right_pad_y_ = d->geom_xpos[3 * r + 1];
    init_left_pad_y_ = d->geom_xpos[3 * l + 1];
    mj_deleteData(d);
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
    const Vec3 tcp = robot.tcp(d), b = ball(d);
    for (int k = 0; k < 3; ++k) memo.v[k] = tcp[k];  // init_tcp
    memo.v[3] = b[0];                                // obj_init_pos (x, y; z is the layout's)
    memo.v[4] = b[1];
    // The x-z caging margin: initial tcp-ball distance in x-z, less the success band.
    memo.v[5] = std::hypot(b[0] - tcp[0], kBallInitZ - tcp[2]) - kXzSuccess;
    memo.phase = 0;
  }

  // The fork's soccer reward (sawyer_soccer_v2.py compute_reward), term by term:
  //   3 * caging + 6.5 * in_place + near_ball, 10 once the x-scaled distance is within 0.07.
  // Our one change: the shaped part is capped at 9.5 and 10 is given exactly at success (the
  // unscaled test), so reward 10 and success stay the same thing (tasks/common.hpp top_band); the
  // fork's shaped part reaches 10.5 before success.
  double shaped_reward(const mjData* d, const Robot& robot, const EpisodeMemo& memo) const {
    const Vec3 tcp = robot.tcp(d), b = ball(d), g = goal(d);
    const Vec3 init_tcp = {memo.v[0], memo.v[1], memo.v[2]};
    const Vec3 ball_init = {memo.v[3], memo.v[4], kBallInitZ};
    const double tcp_to_ball = distance(tcp, b);
    // Margins read from the current ball, as the fork: in_place's is the ball's x-scaled
    // displacement so far (0 until the ball moves, so pushing it anywhere pays), near_ball's
    // the distance from the initial tcp to where the ball is now.
    const double near_ball = tolerance(tcp_to_ball, 0, kNearBall, distance(b, init_tcp));
    double in_place = tolerance(x_scaled(b, g), 0, kSuccessRadius, x_scaled(b, ball_init));
    // The goal-line penalty: past 10 cm in front of the goal but more than 10 cm beside it.
    const double goal_line = g[1] - 0.1;
    if (b[1] > goal_line && std::abs(b[0] - g[0]) > 0.1) {
      in_place = std::clamp(in_place - 2.0 * (b[1] - goal_line) / (1.0 - goal_line), 0.0, 1.0);
    }
    return 3.0 * caging(d, robot, memo) + 6.5 * in_place + near_ball;
  }

  // The fork's soccer-specific caging: the pads straddling the ball in y, the tcp at its centre
  // in x-z, (caging + gripping) / 2 with gripping = the pads close on the ball once caged.
  double caging(const mjData* d, const Robot& robot, const EpisodeMemo& memo) const {
    const Vec3 tcp = robot.tcp(d), b = ball(d);
    const double right = b[1] - robot.right_pad(d)[1];  // ball beyond the right (-y) pad
    const double left = robot.left_pad(d)[1] - b[1];    // left (+y) pad beyond the ball
    const double right_margin = std::abs(std::abs(b[1] - init_right_pad_y_) - kPadSuccess);
    const double left_margin = std::abs(std::abs(b[1] - init_left_pad_y_) - kPadSuccess);
    const double y_caging = hamacher(tolerance(right, kCageRadius, kPadSuccess, right_margin),
                                     tolerance(left, kCageRadius, kPadSuccess, left_margin));
    const double y_gripping = hamacher(tolerance(right, kCageRadius, kGripSuccess, right_margin),
                                       tolerance(left, kCageRadius, kGripSuccess, left_margin));
    const double xz = std::hypot(tcp[0] - b[0], tcp[2] - b[2]);
    const double xz_caging = tolerance(xz, 0, kXzSuccess, memo.v[5]);
    const double cage = hamacher(y_caging, xz_caging);
    const double gripping = cage > 0.95 ? y_gripping : 0.0;
    return 0.5 * (cage + gripping);
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    return top_band(shaped_reward(d, robot, memo), success_test(d));
  }

  bool success(const mjModel*, const mjData* d, const Robot&) const override {
    return success_test(d);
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
  bool success_test(const mjData* d) const { return distance(ball(d), goal(d)) <= kSuccessRadius; }
  double init_right_pad_y_ = 0, init_left_pad_y_ = 0;
  int ball_body_ = -1, ball_joint_ = -1, goal_mocap_ = -1, goal_site_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_soccer() { return std::make_unique<Soccer>(); }

}  // namespace hands::envs
