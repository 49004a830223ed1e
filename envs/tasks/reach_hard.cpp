// reach-hard: move the tool to a green goal far to the left or right of the hand, without any
// vertical motion (hand box z fixed at 0.05). A coin flip picks the side per episode; at reset the
// goal lies outside the hand camera's view and inside the third-person camera's.
// Layout: pos[0] = goal. Train: left (-0.2, 0.85) or right (-0.2, 0.35); test: x in [-0.5, 0.1]
// at y 0.9 (left) or 0.3 (right); z 0.05. Success: |tcp - goal| <= 0.0575 (the fork's 0.06 at its
// lower hand; below). Reward (the fork's): tolerance(|tcp - goal|, (0, radius), margin = the
// initial distance) in [0, 1], 10 at success.
#include <cmath>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

// The authors' radius is 0.06 around the goal (z 0.05), with their hand resting at z ~ 0.0463
// (their weld sags under the Sawyer arm) and the tcp 4.5 cm lower: 4.9 cm below the goal, which
// leaves 3.5 cm in xy (AUDIT-TASKS.md, corrections). Ours rests at 0.0494 and cannot go lower (the
// fingertips would press on the table), so the radius is the one that leaves the same 3.5 cm at our
// tcp's 4.56 cm below the goal: sqrt(0.035^2 + 0.0456^2) = 0.0575 (0.06 gave 4.0 cm, 1.3 x the
// area). The reward's top band uses it too, so it stays the success region.
constexpr double kSuccessRadius = 0.0575;

// Per side (0 = left, 1 = right): the goal's train point and test segment.
const Box3 kNarrow[2] = {{{-0.2, 0.85, 0.05}, {-0.2, 0.85, 0.05}},
                         {{-0.2, 0.35, 0.05}, {-0.2, 0.35, 0.05}}};
const Box3 kWide[2] = {{{-0.5, 0.9, 0.05}, {0.1, 0.9, 0.05}}, {{-0.5, 0.3, 0.05}, {0.1, 0.3, 0.05}}};

class ReachHard final : public Task {
 public:
  ReachHard() : Task(make_info()) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "reach-hard";
    t.asset = "reach_hard.xml";
    t.observability = Observability::Low;
    t.hand_init = {-0.2, 0.6, 0.05};
    t.hand_low = {-0.6, 0.2, 0.05};
    t.hand_high = {0.2, 1.0, 0.05};
    // One entry spanning both sides (the split tests check x and y against it); the per-side
    // boxes are kNarrow / kWide.
    t.objects = {{"goal", {{-0.2, 0.35, 0.05}, {-0.2, 0.85, 0.05}},
                  {{-0.5, 0.3, 0.05}, {0.1, 0.9, 0.05}}}};
    t.notes = "coin flip: goal left (y 0.85 train / 0.9 test) or right (y 0.35 / 0.3); hand z locked "
              "at 0.05";
    return t;
  }

  void bind(const mjModel* m) override { goal_mocap_ = require_mocap(m, "goal"); }

  Layout sample_layout(Rng& rng, Split split) const override {
    Layout layout;
    layout.flip = rng.uniform() < 0.5f ? 0 : 1;
    if (split == Split::Train) {
      layout.pos[0] = kNarrow[layout.flip].sample(rng);
      return layout;
    }
    do {
      layout.pos[0] = kWide[layout.flip].sample(rng);
    } while (in_narrow(layout));
    return layout;
  }

  bool in_narrow(const Layout& layout) const override {
    return kNarrow[layout.flip].contains_xy(layout.pos[0]);
  }

  void place(const mjModel*, mjData* d, const Layout& layout) const override {
    set_mocap_pos(d, goal_mocap_, layout.pos[0]);
  }

  void begin_episode(const mjModel*, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override {
    memo.v[0] = distance(robot.tcp(d), goal(d));  // the reach term's margin
    memo.phase = 0;
  }

  float reward(const mjModel*, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    const double dist = distance(robot.tcp(d), goal(d));
    // The authors' fork: the bare tolerance in [0, 1] (Meta-World v2 proper scales it by 10), and
    // 10 at success, so the success bonus dominates the shaping ten times more than in v2.
    return top_band(tolerance(dist, 0, kSuccessRadius, memo.v[0]), dist <= kSuccessRadius);
  }

  bool success(const mjModel*, const mjData* d, const Robot& robot) const override {
    return distance(robot.tcp(d), goal(d)) <= kSuccessRadius;
  }

  void expert(const mjModel*, const mjData* d, const Robot& robot, EpisodeMemo&,
              float* action) const override {
    // Straight at the goal in the plane the hand is locked to.
    const Vec3 tcp = robot.tcp(d);
    const Vec3 g = goal(d);
    move_towards(action, tcp, {g[0], g[1], tcp[2]});
    action[3] = -1.0f;
  }

 private:
  Vec3 goal(const mjData* d) const {
    const mjtNum* p = d->mocap_pos + 3 * goal_mocap_;
    return {p[0], p[1], p[2]};
  }
  int goal_mocap_ = -1;
};

}  // namespace

std::unique_ptr<Task> make_reach_hard() { return std::make_unique<ReachHard>(); }

}  // namespace hands::envs
