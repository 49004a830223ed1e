// envs::Batch — N environments of one task as structure-of-arrays, stepped in parallel.
//
// One agent step = `action_repeat` env steps; one env step = clip action, target += 0.01 a[0:3]
// (clipped to the task's hand box), mocap = where the reference arm reaches for that target
// (Workspace), gripper ctrl = a[last], then `frame_skip` mj_steps. Rewards
// are summed over the repeat (the DrQ-v2 default, not the authors' r0 + 0.99 r1).
//
// Auto-reset follows EnvPool: the step that reaches the time limit returns the episode's final
// observation with done = 1; the next step() resets that env instead (its action is ignored) and
// returns the first observation with first = 1 and reward 0.
//
// Every env draws its layouts from its own counter-based stream seeded by (seed, env index), so
// results never depend on the thread count or on which other envs share the batch.
#pragma once
#include <mujoco/mujoco.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/checkpoint.hpp"
#include "envs/task.hpp"

namespace hands::envs {

struct BatchConfig {
  std::string task = "button-press";
  int num_envs = 8;
  uint64_t seed = 0;
  Split split = Split::Train;
  std::string shift;        // a named distribution of the task (Task::shifts()); "" = the split's
  int first_env = 0;        // global index of env 0: a batch of 1 can be env i of a larger one
  int action_repeat = 2;
  int frame_skip = 0;       // physics steps per env step; 0 = the task's (Meta-World 5)
  int episode_steps = 0;    // agent steps per episode; 0 = the task's (250)
  // Env steps that hold the hand at hand_init before the first obs; 0 = the task's (10). The
  // arm's 50-step hold of Meta-World is done once when the batch is built (every reset restores
  // that settled arm), so a reset only needs a few steps to settle the newly placed objects.
  int reset_hold_steps = 0;
  std::vector<Layout> fixed_layouts;  // non-empty: env i always resets to fixed_layouts[i]
  // Control::EndEffector (the cube suite): scale of the task's idle end-effector drift, the
  // authors' stale-state IK (CUBE.md section 1): 1 = theirs, 0 = an arm that holds still.
  double drift = 1.0;
};

// Accumulated wall time per stage of step(), in seconds.
struct BatchTimes {
  double validate = 0, physics = 0;
  int64_t steps = 0;
};

class Batch {
 public:
  explicit Batch(BatchConfig config);
  ~Batch();
  Batch(const Batch&) = delete;
  Batch& operator=(const Batch&) = delete;

  // Resets every env now (the constructor already did once).
  void reset_all();
  // Restarts every env's layout stream from (seed, env index) and resets every env: the batch is
  // then the one a fresh Batch with this seed starts as (the Python module's reset(seed=...)).
  void reseed(uint64_t seed);
  // Replaces the fixed layouts (at least size() of them); env i resets to layouts[i] from its
  // next reset on (an evaluation's fresh episodes: set, then reset_all()).
  void set_fixed_layouts(std::vector<Layout> layouts);
  // Advances every env by one agent step. `actions` is (N, A); a NaN or infinite component is an
  // Error naming the env and the component, raised before any env moves.
  void step(const float* actions);  // (N, A)
  // Everything a step depends on (MuJoCo state incl. solver warm start, per-env RNG, layout,
  // episode counters and the output arrays), so a restored batch continues bit for bit.
  void save(ByteWriter& w) const;
  void load(ByteReader& r);  // throws Error if it was saved by a different task or size

  // The expert's action for every env, from privileged state.
  void expert_actions(float* actions);  // (N, A) out

  int size() const { return n_; }
  int action_dim() const { return task_->info().action_dim; }
  int proprio_dim() const { return task_->info().proprio_dim; }
  const Task& task() const { return *task_; }
  const BatchConfig& config() const { return config_; }
  const mjModel* model() const { return model_; }
  mjData* const* data() const { return data_.data(); }  // (N)
  const Robot& robot() const { return robot_; }
  const Workspace& workspace() const { return workspace_; }

  const float* proprio() const { return proprio_.data(); }          // (N, P)
  const float* reward() const { return reward_.data(); }            // (N) summed over the repeat
  const uint8_t* success() const { return success_.data(); }        // (N) held after this step
  const uint8_t* episode_success() const { return ep_success_.data(); }  // (N) held this episode
  const uint8_t* done() const { return done_.data(); }              // (N) episode over
  // (N) the episode ended by the task's termination (success, terminate_on_success), not by the
  // time limit: a learner does not bootstrap through it.
  const uint8_t* terminal() const { return terminal_.data(); }
  const uint8_t* first() const { return first_.data(); }            // (N) first obs of an episode
  const int32_t* episode_step() const { return ep_step_.data(); }   // (N)
  const Layout& layout(int env) const { return layout_[env]; }
  // Envs reset because MuJoCo flagged the simulation unstable (counted, not fatal).
  int64_t instabilities() const { return instabilities_.load(); }
  const BatchTimes& times() const { return times_; }
  int64_t physics_steps_per_agent_step() const {
    return int64_t{config_.action_repeat} * config_.frame_skip;
  }

 private:
  void reset_env(int i);
  void step_env(int i, const float* action);
  void write_proprio(int i);
  bool unstable(const mjData* d) const;
  void compute_home();

  BatchConfig config_;
  int n_ = 0;
  std::unique_ptr<Task> task_;
  mjModel* model_ = nullptr;
  Robot robot_;
  Workspace workspace_;
  std::vector<mjData*> data_;
  std::array<mjtNum, 9> home_qpos_{}, home_qvel_{};  // the settled arm at hand_init

  std::vector<Rng> rng_;             // (N)
  std::vector<Layout> layout_;       // (N)
  std::vector<EpisodeMemo> memo_;    // (N)
  std::vector<double> yaw_;          // (N) mocap yaw, for 5-D actions
  std::vector<float> proprio_;       // (N, P)
  std::vector<float> reward_;        // (N)
  std::vector<uint8_t> success_, ep_success_, done_, first_, terminal_;  // (N)
  std::vector<int32_t> ep_step_;     // (N)
  std::atomic<int64_t> instabilities_{0};
  BatchTimes times_;
};

// Number of MuJoCo warnings raised in this process so far (all envs, all batches).
int64_t mujoco_warning_count();

}  // namespace hands::envs
