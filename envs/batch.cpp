#include "envs/batch.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>

#include "core/error.hpp"
#include "core/timer.hpp"

namespace hands::envs {

namespace {

constexpr double kActionScale = 0.01;  // metres of mocap travel per unit action per env step
constexpr double kYawScale = 0.05;     // radians of mocap yaw per unit action per env step

std::atomic<int64_t> g_warnings{0};

// MuJoCo's default handler prints and appends to MUJOCO_LOG.TXT in the working directory; a
// batch counts instead and reacts per env (see Batch::unstable).
void count_warning(const char*) { g_warnings.fetch_add(1); }

void install_warning_handler() {
  static std::once_flag once;
  std::call_once(once, [] { mju_user_warning = count_warning; });
}

void set_yaw_quat(mjtNum* quat, double yaw) {
  quat[0] = std::cos(0.5 * yaw);
  quat[1] = 0;
  quat[2] = 0;
  quat[3] = std::sin(0.5 * yaw);
}

}  // namespace

int64_t mujoco_warning_count() { return g_warnings.load(); }

Batch::Batch(BatchConfig config) : config_(std::move(config)) {
  install_warning_handler();
  if (config_.num_envs < 1) throw ArgError("envs", "need at least one env");
  if (config_.action_repeat < 1) throw ArgError("action_repeat", "must be >= 1");
  if (config_.frame_skip < 0) throw ArgError("frame_skip", "must be >= 1 (0 = the task's)");
  n_ = config_.num_envs;
  task_ = make_task(config_.task);
  if (config_.episode_steps <= 0) config_.episode_steps = task_->info().episode_steps;
  if (config_.frame_skip == 0) config_.frame_skip = task_->info().frame_skip;
  if (config_.reset_hold_steps == 0) config_.reset_hold_steps = task_->info().reset_hold_steps;
  if (config_.reset_hold_steps < 0) throw ArgError("reset_hold_steps", "must be >= 0");
  if (!(config_.drift >= 0 && config_.drift <= 4)) throw ArgError("drift", "must be in [0, 4] (1 = the authors' drift)");
  if (config_.drift != 1.0 && task_->info().control != Control::EndEffector) {
    throw ArgError("drift", "only the cube suite's end-effector control drifts (task " + config_.task + ")");
  }
  // Refuses an unknown shift before anything is built.
  if (!config_.shift.empty()) {
    Rng probe(0, 0);
    (void)task_->sample_layout(probe, config_.split, config_.shift);
  }
  if (!config_.fixed_layouts.empty() && static_cast<int>(config_.fixed_layouts.size()) < n_) {
    throw ArgError("envs", "more envs than fixed layouts (" +
                               std::to_string(config_.fixed_layouts.size()) + ")");
  }
  model_ = load_model(*task_);
  robot_.bind(model_);
  task_->bind(model_);
  compute_home();

  data_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    data_[i] = mj_makeData(model_);
    if (!data_[i]) throw Error("mj_makeData failed");
  }
  const int p = proprio_dim();
  rng_.resize(n_);
  for (int i = 0; i < n_; ++i) rng_[i].reseed(config_.seed, static_cast<uint64_t>(config_.first_env + i));
  layout_.resize(n_);
  memo_.resize(n_);
  yaw_.assign(n_, 0.0);
  proprio_.assign(static_cast<size_t>(n_) * p, 0.f);
  reward_.assign(n_, 0.f);
  success_.assign(n_, 0);
  ep_success_.assign(n_, 0);
  done_.assign(n_, 0);
  first_.assign(n_, 0);
  terminal_.assign(n_, 0);
  ep_step_.assign(n_, 0);
  reset_all();
}

Batch::~Batch() {
  for (mjData* d : data_) mj_deleteData(d);
  if (model_) mj_deleteModel(model_);
}

// The arm's posture with the hand at hand_init: settle the weld from the joints' spring
// reference once (far longer than Meta-World's 50-step hold), so every reset starts from the
// same converged, resting arm.
void Batch::compute_home() {
  mjData* d = mj_makeData(model_);
  const TaskInfo& info = task_->info();
  for (int j = 0; j < 9; ++j) d->qpos[robot_.arm_qpos[j]] = model_->qpos_spring[robot_.arm_qpos[j]];
  for (int k = 0; k < 3; ++k) d->mocap_pos[3 * robot_.mocap + k] = info.hand_init[k];
  set_yaw_quat(d->mocap_quat + 4 * robot_.mocap, info.hand_init_yaw);
  d->ctrl[robot_.finger_ctrl[0]] = info.open_grip_ctrl;
  d->ctrl[robot_.finger_ctrl[1]] = info.open_grip_ctrl;
  for (int s = 0; s < 4000; ++s) mj_step(model_, d);
  for (int j = 0; j < 9; ++j) {
    home_qpos_[j] = d->qpos[robot_.arm_qpos[j]];
    home_qvel_[j] = d->qvel[robot_.arm_dof[j]];
  }
  const bool bad = unstable(d);
  mj_deleteData(d);
  if (bad) throw Error(info.name + ": the arm did not settle at hand_init");
}

bool Batch::unstable(const mjData* d) const {
  return d->warning[mjWARN_BADQACC].number > 0 || d->warning[mjWARN_BADQPOS].number > 0 ||
         d->warning[mjWARN_BADQVEL].number > 0 || d->warning[mjWARN_BADCTRL].number > 0 ||
         d->warning[mjWARN_CNSTRFULL].number > 0 || d->warning[mjWARN_CONTACTFULL].number > 0;
}

void Batch::set_fixed_layouts(std::vector<Layout> layouts) {
  if (static_cast<int>(layouts.size()) < n_) {
    throw ArgError("envs", "more envs than fixed layouts (" + std::to_string(layouts.size()) + ")");
  }
  config_.fixed_layouts = std::move(layouts);
}

void Batch::reset_all() {
  tbb::parallel_for(0, n_, [&](int i) { reset_env(i); });
}

void Batch::reseed(uint64_t seed) {
  config_.seed = seed;
  for (int i = 0; i < n_; ++i) rng_[i].reseed(seed, static_cast<uint64_t>(config_.first_env + i));
  reset_all();
}

void Batch::reset_env(int i) {
  const TaskInfo& info = task_->info();
  mjData* d = data_[i];
  for (int attempt = 0;; ++attempt) {
    layout_[i] = config_.fixed_layouts.empty()
                     ? task_->sample_layout(rng_[i], config_.split, config_.shift)
                     : config_.fixed_layouts[i];
    mj_resetData(model_, d);
    for (int j = 0; j < 9; ++j) {
      d->qpos[robot_.arm_qpos[j]] = home_qpos_[j];
      d->qvel[robot_.arm_dof[j]] = home_qvel_[j];
    }
    task_->place(model_, d, layout_[i]);
    yaw_[i] = info.hand_init_yaw;
    set_yaw_quat(d->mocap_quat + 4 * robot_.mocap, yaw_[i]);
    const Vec3 start = task_->hand_start(layout_[i]);
    for (int k = 0; k < 3; ++k) d->mocap_pos[3 * robot_.mocap + k] = start[k];
    d->ctrl[robot_.finger_ctrl[0]] = info.open_grip_ctrl;
    d->ctrl[robot_.finger_ctrl[1]] = info.open_grip_ctrl;
    for (int s = 0; s < config_.reset_hold_steps * config_.frame_skip; ++s) mj_step(model_, d);
    mj_forward(model_, d);
    if (!unstable(d)) break;
    instabilities_.fetch_add(1);
    if (attempt == 10) throw Error(info.name + ": env " + std::to_string(i) + " unstable at reset");
  }
  task_->begin_episode(model_, d, robot_, memo_[i]);
  ep_step_[i] = 0;
  first_[i] = 1;
  done_[i] = 0;
  terminal_[i] = 0;
  reward_[i] = 0.f;
  // The reset observation is not a step: success is first tested after the first action.
  success_[i] = 0;
  ep_success_[i] = 0;
  write_proprio(i);
}

void Batch::step_env(int i, const float* action_in) {
  const TaskInfo& info = task_->info();
  const int a_dim = info.action_dim;
  mjData* d = data_[i];
  float a[8];
  for (int k = 0; k < a_dim; ++k) a[k] = std::clamp(action_in[k], -1.0f, 1.0f);
  mjtNum* mocap = d->mocap_pos + 3 * robot_.mocap;
  if (info.control == Control::EndEffector) {
    // The cube suite: success is tested after every env step and ends the episode there (the
    // authors' action-repeat wrapper stops at done); rewards are discounted over the repeat.
    double reward = 0, weight = 1;
    bool success = false;
    for (int r = 0; r < config_.action_repeat && !success; ++r) {
      for (int s = 0; s < config_.frame_skip; ++s) {
        task_->apply_action(model_, d, robot_, a, s, config_.frame_skip, config_.drift);
        mj_step(model_, d);
      }
      if (unstable(d)) {
        instabilities_.fetch_add(1);
        reset_env(i);
        return;
      }
      mj_forward(model_, d);  // contacts and positions of the state reached, for reward and obs
      reward += weight * task_->step_reward(model_, d, robot_, memo_[i]);
      weight *= info.repeat_discount;
      success = task_->success(model_, d, robot_);
    }
    reward_[i] = static_cast<float>(reward);
    success_[i] = success ? 1 : 0;
    ep_success_[i] = ep_success_[i] || success ? 1 : 0;
    first_[i] = 0;
    ep_step_[i] += 1;
    terminal_[i] = success && info.terminate_on_success ? 1 : 0;
    done_[i] = terminal_[i] || ep_step_[i] >= config_.episode_steps ? 1 : 0;
    write_proprio(i);
    return;
  }
  float reward = 0.f;
  for (int r = 0; r < config_.action_repeat; ++r) {
    // The action moves the commanded target inside the hand box, as in Meta-World; the weld
    // follows where the reference arm would get to (Workspace). The commanded target is not
    // stored: it is recovered from the mocap, so a saved mjData is the whole state.
    Vec3 target = workspace_.commanded({mocap[0], mocap[1], mocap[2]});
    for (int k = 0; k < 3; ++k) {
      target[k] = std::clamp(target[k] + kActionScale * a[k], info.hand_low[k], info.hand_high[k]);
    }
    target = workspace_.reachable(target);
    for (int k = 0; k < 3; ++k) mocap[k] = target[k];
    if (a_dim == 5) {
      // The fork accumulates yaw without bound; ours stops at +-pi, inside our wrist joint's
      // +-3.05 rad (the Sawyer's right_j6 turns +-4.71), so the weld never pulls against a joint
      // limit. The peg variants need at most a quarter turn either way.
      yaw_[i] = std::clamp(yaw_[i] + kYawScale * a[3], -M_PI, M_PI);
      set_yaw_quat(d->mocap_quat + 4 * robot_.mocap, yaw_[i]);
    }
    d->ctrl[robot_.finger_ctrl[0]] = a[a_dim - 1];
    d->ctrl[robot_.finger_ctrl[1]] = a[a_dim - 1];
    for (int s = 0; s < config_.frame_skip; ++s) mj_step(model_, d);
    if (unstable(d)) {
      // MuJoCo already reset this mjData; start a clean episode and count it.
      instabilities_.fetch_add(1);
      reset_env(i);
      return;
    }
    reward += task_->reward(model_, d, robot_, memo_[i]);
  }
  // Tested once per agent step, on its last env step: the authors' action-repeat wrapper returns
  // the last sub-step's info (AUDIT-TASKS.md section 10).
  const bool success = task_->success(model_, d, robot_);
  reward_[i] = reward;
  success_[i] = success ? 1 : 0;
  ep_success_[i] = ep_success_[i] || success ? 1 : 0;
  first_[i] = 0;
  ep_step_[i] += 1;
  done_[i] = ep_step_[i] >= config_.episode_steps ? 1 : 0;
  write_proprio(i);
}

void Batch::write_proprio(int i) {
  task_->proprio(model_, data_[i], robot_, proprio_.data() + static_cast<size_t>(i) * proprio_dim());
}

void Batch::step(const float* actions) {
  Stopwatch watch;
  const int a_dim = action_dim();
  for (int i = 0; i < n_; ++i) {
    for (int k = 0; k < a_dim; ++k) {
      const float v = actions[static_cast<size_t>(i) * a_dim + k];
      if (!std::isfinite(v)) {
        throw Error("action of env " + std::to_string(i) + ", component " + std::to_string(k) +
                    " is " + (std::isnan(v) ? "NaN" : "infinite"));
      }
    }
  }
  times_.validate += watch.seconds();
  watch.reset();
  // One env per task: an env's step is never split, and no result depends on the partition.
  tbb::parallel_for(tbb::blocked_range<int>(0, n_, 1), [&](const tbb::blocked_range<int>& r) {
    for (int i = r.begin(); i < r.end(); ++i) {
      if (done_[i]) {
        reset_env(i);
      } else {
        step_env(i, actions + static_cast<size_t>(i) * a_dim);
      }
    }
  });
  times_.physics += watch.seconds();
  times_.steps += 1;
}

void Batch::expert_actions(float* actions) {
  const int a_dim = action_dim();
  for (int i = 0; i < n_; ++i) {
    task_->expert(model_, data_[i], robot_, memo_[i], actions + static_cast<size_t>(i) * a_dim);
  }
}

}  // namespace hands::envs

namespace hands::envs {

void Batch::save(ByteWriter& w) const {
  w.put_string(task_->info().name);
  w.put<int32_t>(n_);
  // mjData's main buffer holds every array (state, warm start, derived positions and contacts),
  // so a restored env is the same env, whatever reads it next.
  for (const mjData* d : data_) {
    w.put(d->time);
    w.put_array(static_cast<const uint8_t*>(d->buffer), static_cast<size_t>(d->nbuffer));
  }

  std::vector<Rng::State> rng(n_);
  for (int i = 0; i < n_; ++i) rng[i] = rng_[i].state();
  w.put_vector(rng);
  w.put_vector(layout_);
  w.put_vector(memo_);
  w.put_vector(yaw_);
  w.put_vector(proprio_);
  w.put_vector(reward_);
  w.put_vector(success_);
  w.put_vector(ep_success_);
  w.put_vector(done_);
  w.put_vector(first_);
  w.put_vector(terminal_);
  w.put_vector(ep_step_);
  w.put<int64_t>(instabilities_.load());
}

void Batch::load(ByteReader& r) {
  const std::string task = r.get_string();
  const int32_t n = r.get<int32_t>();
  if (task != task_->info().name || n != n_) {
    throw Error("batch state is for " + std::to_string(n) + " envs of " + task + ", not " +
                std::to_string(n_) + " of " + task_->info().name);
  }
  for (mjData* d : data_) {
    d->time = r.get<mjtNum>();
    r.get_array(static_cast<uint8_t*>(d->buffer), static_cast<size_t>(d->nbuffer));
    // The contact count lives outside the buffer; contacts are recomputed by the next step.
    d->ncon = 0;
  }

  std::vector<Rng::State> rng(n_);
  r.get_array(rng.data(), rng.size());
  for (int i = 0; i < n_; ++i) rng_[i].set_state(rng[i]);
  r.get_array(layout_.data(), layout_.size());
  r.get_array(memo_.data(), memo_.size());
  r.get_array(yaw_.data(), yaw_.size());
  r.get_array(proprio_.data(), proprio_.size());
  r.get_array(reward_.data(), reward_.size());
  r.get_array(success_.data(), success_.size());
  r.get_array(ep_success_.data(), ep_success_.size());
  r.get_array(done_.data(), done_.size());
  r.get_array(first_.data(), first_.size());
  r.get_array(terminal_.data(), terminal_.size());
  r.get_array(ep_step_.data(), ep_step_.size());
  instabilities_.store(r.get<int64_t>());
}

}  // namespace hands::envs
