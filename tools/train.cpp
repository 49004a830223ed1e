#include "tools/train.hpp"

#include <algorithm>
#include <csignal>
#include <deque>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "core/plot.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "envs/batch.hpp"
#include "learn/agents/dac.hpp"
#include "learn/agents/drq.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/agents/learner.hpp"
#include "learn/replay/demos.hpp"
#include "learn/replay/replay.hpp"
#include "render/atlas.hpp"
#include "tools/cameras.hpp"
#include "tools/eval_tally.hpp"
#include "tools/frame_stacks.hpp"
#include "tools/common.hpp"
#include "tools/dagger.hpp"
#include "tools/interchange.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

volatile std::sig_atomic_t g_signal = 0;
void on_signal(int sig) { g_signal = sig; }

// The exit code of a run stopped by `sig` after its checkpoint (the shell's 128 + signal).
int stop_code(int sig) { return 128 + sig; }

// Env steps per agent step: 2 (DrQ-v2's and the authors' DrQ), learner=dac 1 (the paper's
// Table 6). Frames count env steps.
int action_repeat_of(const Args& a) { return a.get_string("learner") == "dac" ? 1 : 2; }

// Keys that may differ between a run and its resumption (they do not change what is computed).
bool resumable_key(const std::string& k) {
  return k == "frames" || k == "threads" || k == "resume" || k == "halt_at" || k == "halt_in_eval";
}

// learning_curves.png: train and test success of the evaluations and the training episodes'
// success, EWMA-smoothed (alpha 0.5, as the paper's DrQ-v2 plots), against frames.
void plot_curves(const std::string& dir, const std::string& title) {
  const auto ev = read_csv_columns((fs::path(dir) / "eval.csv").string());
  const auto tr = read_csv_columns((fs::path(dir) / "train.csv").string());
  std::vector<PlotSeries> series;
  if (!tr.at("frame").empty()) {
    PlotSeries s{"train episodes", tr.at("frame"), ewma(tr.at("success"), 0.05), {150, 150, 150}};
    s.markers = false;
    series.push_back(std::move(s));
  }
  series.push_back({"eval train", ev.at("frame"), ewma(ev.at("train_success"), 0.5), palette_colour(0)});
  series.push_back({"eval test", ev.at("frame"), ewma(ev.at("test_success"), 0.5), palette_colour(1)});
  PlotSpec spec;
  spec.title = title;
  spec.x_label = "frames";
  spec.y_label = "success (EWMA)";
  spec.y_percent = true;
  write_line_plot((fs::path(dir) / "learning_curves.png").string(), spec, series);
}

// The replay's slack (learn/replay/replay.hpp): physical steps per env beyond the logical ring,
// so the steps written after a checkpoint never overwrite the window it recorded. Every loop
// iteration adds one step to each env's ring; a checkpoint is due every `ckpt_every` frames, and
// an iteration brings repeat * n frames less those of the envs that reset in it (each env one
// iteration in episode_steps + 1 when episodes run to their time limit). Episodes the task ends
// early (the cube suite's success) reset more often: the loop also checkpoints once `slack`
// iterations have passed since the last checkpoint. 0 with checkpoint_every=0 (only SIGTERM /
// USR1 / the end checkpoint): a resume then checks the window instead (Replay::window_intact).
int64_t replay_slack(int64_t ckpt_every, int repeat, int n, int episode_steps) {
  if (ckpt_every <= 0) return 0;
  const int64_t per_iteration = int64_t{repeat} * n;
  const int64_t steps = (ckpt_every + per_iteration - 1) / per_iteration + 1;
  return steps + (steps + episode_steps - 1) / std::max(episode_steps, 1) + 1;
}

int64_t replay_steps(const Args& a) {
  const int64_t given = a.get_int("replay_capacity");
  if (given > 0) return given;
  if (a.get_string("learner") == "drq") return 100000;  // DrQ's (CUBE.md section 7)
  if (a.get_string("learner") == "dac") return 15000;   // the paper's Table 6
  const std::string& task = a.get_string("task");
  // The cube suite: the authors' DrQ buffer of 1e5 (CUBE.md section 7).
  return (task == "handle-press-side" || task == "button-press" || task == "reach-hard" || task == "cube-grasp")
             ? 100000
             : 400000;
}

// The training loop's state (all of it is in the checkpoint, stored raw).
struct TrainLoop {
  int64_t agent_steps = 0, updates = 0, episodes = 0, iteration = 0, evals = 0;
  int64_t next_eval = 0, next_ckpt = 0, update_credit = 0;
  int64_t last_eval_frame = -1;  // the frame of the latest evaluation (-1: none yet)
  double elapsed = 0;  // wall seconds of earlier sessions of this run
  double last_train_success = -1, last_test_success = -1, last_train_eval = -1;
};

class Trainer {
 public:
  explicit Trainer(const Args& args);
  int run();

 private:
  bool evaluate();
  int stop(const char* where);
  void save_checkpoint();
  void load_checkpoint();
  void act(float* actions);
  void log_train(double fps, double ups);
  std::string progress_line(double fps, double ups) const;

  Args args_;
  std::string dir_;
  envs::Split split_ = envs::Split::Train;
  int n_ = 0, a_dim_ = 0, p_dim_ = 0, stack_ = 3, size_ = 84;
  int repeat_ = 2;  // env steps per agent step: action_repeat_of(args)
  std::unique_ptr<learn::Demos> demos_;  // learner=dac: the expert's demonstrations
  int64_t total_frames_ = 0, seed_steps_ = 0, update_every_ = 2, eval_every_ = 0, ckpt_every_ = 0;
  int64_t halt_at_ = 0;
  bool halt_in_eval_ = false;
  std::unique_ptr<ThreadLimit> threads_;
  std::unique_ptr<envs::Batch> batch_;
  // One batch per evaluation distribution: Meta-World's train and test (fixed layouts); the cube
  // suite's train and each test distribution of the run's shift family (fresh layouts per
  // evaluation, set before each one).
  std::vector<envs::Distribution> eval_dists_;
  std::vector<std::unique_ptr<envs::Batch>> eval_batches_;
  // The evaluation's atlas, and the validation sample's own (validation=1): where an env's tile
  // sits in the framebuffer can move a silhouette pixel, and the train and test envs must see
  // exactly what they see in a run without validation.
  std::unique_ptr<render::Atlas> atlas_, eval_atlas_, val_atlas_;
  std::unique_ptr<learn::Replay> replay_;
  std::unique_ptr<learn::Learner> agent_;
  std::unique_ptr<CsvLog> train_csv_, eval_csv_, episodes_csv_;
  std::vector<uint8_t> no_frames_;

  TrainLoop loop_;  // all of it is in the checkpoint
  Rng act_rng_, sample_rng_;
  std::vector<double> ep_reward_;           // (N) running episode return
  std::vector<double> window_reward_, window_success_;  // finished episodes since the last row
  learn::LearnerMetrics last_metrics_;
  std::vector<float> actions_, pstack_;
  std::vector<const uint8_t*> ptrs_;
  uint64_t csv_bytes_[3] = {0, 0, 0};  // log sizes a resumed run cuts back to
  int64_t ckpt_iteration_ = 0;         // loop_.iteration of the latest checkpoint
};

}  // namespace

namespace {

// The keys whose default depends on the learner, with learner=drq's value (DrQ's settings,
// CUBE.md section 7 / the paper's Table 7); DrQ-v2's are the keys' own defaults.
const std::vector<std::pair<std::string, std::string>>& drq_defaults() {
  static const std::vector<std::pair<std::string, std::string>> d = {
      {"batch", "128"}, {"lr", "0.001"}, {"seed_frames", "2000"}, {"update_every", "1"}};
  return d;
}

// learner=dagger's values of the shared keys (CUBE.md section 6: Adam 1e-3, evaluation every 5
// epochs, the paper's MLP of 32-32, Linear(512 -> 64)); batch is already 256.
const std::vector<std::pair<std::string, std::string>>& dagger_defaults() {
  static const std::vector<std::pair<std::string, std::string>> d = {
      {"lr", "0.001"}, {"eval_every", "5"}, {"hidden", "32"}, {"feature_dim", "64"}};
  return d;
}

int64_t dagger_epochs(const Args& a) { return a.get_int("rounds") * a.get_int("epochs_per_round"); }

// learner=dac's (the paper's Table 6: batch 512, Adam 1e-3, 200 seed steps at action repeat 1,
// feature 64, actor and critic 256; TD3's 1-step target, one update per step).
const std::vector<std::pair<std::string, std::string>>& dac_defaults() {
  static const std::vector<std::pair<std::string, std::string>> d = {
      {"batch", "512"}, {"lr", "0.001"}, {"seed_frames", "200"}, {"update_every", "1"},
      {"nstep", "1"}, {"feature_dim", "64"}, {"hidden", "256"}};
  return d;
}

// Which learners read a key that not every learner reads; giving it with another is an error.
// The RL loop's keys (replay, seed phase, update schedule, checkpoint interval, the conv encoder)
// are not DAgger's; DAgger's rounds and dataset keys are no RL learner's. (precision is every
// learner's: DAgger's ResNet runs its convolutions and Linear layers in it too.)
const std::vector<std::pair<std::string, std::vector<std::string>>>& learner_keys() {
  static const std::vector<std::string> rl = {"drqv2", "drq", "dac"};
  static const std::vector<std::pair<std::string, std::vector<std::string>>> k = {
      {"std_steps", {"drqv2"}},       {"init", {"drqv2"}},
      {"beta3", {"drqv2"}},           {"beta_h", {"drqv2"}},
      {"timeout_terminal", {"drq"}},  {"init_temperature", {"drq"}},
      {"aug", {"drq", "dac"}},        {"actor_every", {"drq", "dac"}},
      {"target_every", {"drq", "dac"}}, {"demos", {"dac"}},
      {"expl_std", {"dac"}},          {"target_noise", {"dac"}},
      {"target_clip", {"dac"}},       {"gp_weight", {"dac"}},
      {"absorbing", {"dac"}},         {"disc_hidden", {"dac"}},
      {"rounds", {"dagger"}},         {"episodes_per_round", {"dagger"}},
      {"epochs_per_round", {"dagger"}}, {"base_width", {"dagger"}},
      {"halt_at_rows", {"dagger"}},
      {"seed_frames", rl},            {"checkpoint_every", rl},
      {"replay_capacity", rl},        {"update_every", rl},
      {"nstep", rl},                  {"encoder_layers", rl},
      {"validation", rl}};
  return k;
}

}  // namespace

std::unique_ptr<learn::Learner> make_learner(const Args& a, const LearnerShape& shape,
                                             const learn::Demos* demos) {
  const std::string learner = a.get_string("learner"), task = a.get_string("task");
  const std::string agent_name = a.get_string("agent");
  const int size = static_cast<int>(a.get_int("size"));
  const uint64_t seed = static_cast<uint64_t>(a.get_int("seed"));
  const kernels::Precision precision = kernels::parse_precision(a.get_string("precision").c_str());
  if (learner == "dac") {
    if (!demos) throw Error("make_learner: learner=dac needs its demonstrations");
    learn::DacConfig dc = learn::dac_preset(agent_name);
    dc.height = dc.width = size;
    dc.frame_stack = shape.frame_stack;
    dc.action_dim = shape.action_dim;
    dc.feature_dim = static_cast<int>(a.get_int("feature_dim"));
    dc.actor_hidden = dc.critic_hidden = static_cast<int>(a.get_int("hidden"));
    dc.disc_hidden = static_cast<int>(a.get_int("disc_hidden"));
    dc.encoder_layers = static_cast<int>(a.get_int("encoder_layers"));
    dc.batch = static_cast<int>(a.get_int("batch"));
    dc.lr = a.get_float("lr");
    dc.expl_std = static_cast<float>(a.get_float("expl_std"));
    dc.target_noise = static_cast<float>(a.get_float("target_noise"));
    dc.target_clip = static_cast<float>(a.get_float("target_clip"));
    dc.gp_weight = static_cast<float>(a.get_float("gp_weight"));
    dc.absorbing = a.get_bool("absorbing");
    dc.actor_every = static_cast<int>(a.get_int("actor_every"));
    dc.target_every = static_cast<int>(a.get_int("target_every"));
    dc.augment = a.get_string("aug") == "shift";
    dc.precision = precision;
    dc.max_act_batch = shape.max_act_batch;
    dc.seed = seed;
    return std::make_unique<learn::DacAgent>(dc, *demos);
  }
  if (learner == "drq") {
    learn::DrqConfig dc = learn::drq_preset(agent_name);
    dc.height = dc.width = size;
    dc.proprio_dim = shape.proprio_dim;
    dc.action_dim = shape.action_dim;
    dc.feature_dim = static_cast<int>(a.get_int("feature_dim"));
    dc.hidden = static_cast<int>(a.get_int("hidden"));
    dc.encoder_layers = static_cast<int>(a.get_int("encoder_layers"));
    dc.batch = static_cast<int>(a.get_int("batch"));
    dc.lr = a.get_float("lr");
    dc.init_temperature = static_cast<float>(a.get_float("init_temperature"));
    dc.actor_every = static_cast<int>(a.get_int("actor_every"));
    dc.target_every = static_cast<int>(a.get_int("target_every"));
    dc.augment = a.get_string("aug") == "shift";
    dc.timeout_terminal = a.get_bool("timeout_terminal");
    dc.episode_steps = shape.episode_steps;
    dc.precision = precision;
    dc.max_act_batch = shape.max_act_batch;
    dc.seed = seed;
    return std::make_unique<learn::DrqAgent>(dc);
  }
  learn::TaskRegularisers reg = learn::task_regularisers(task);
  // beta3 / beta_h override the task's Table 8 weights (e.g. a reduced study's own tuning).
  if (a.get_float("beta3") >= 0) reg.beta3 = reg.beta3_alt = static_cast<float>(a.get_float("beta3"));
  if (a.get_float("beta_h") >= 0) reg.beta_h = static_cast<float>(a.get_float("beta_h"));
  learn::AgentConfig ac;
  ac.spec = learn::agent_preset(agent_name, reg);
  ac.height = ac.width = size;
  ac.proprio_dim = shape.proprio_dim;
  ac.action_dim = shape.action_dim;
  ac.feature_dim = static_cast<int>(a.get_int("feature_dim"));
  ac.hidden = static_cast<int>(a.get_int("hidden"));
  ac.encoder_layers = static_cast<int>(a.get_int("encoder_layers"));
  ac.batch = static_cast<int>(a.get_int("batch"));
  ac.lr = a.get_float("lr");
  ac.std_steps = a.get_int("std_steps");
  ac.precision = precision;
  ac.max_act_batch = shape.max_act_batch;
  ac.seed = seed;
  return std::make_unique<learn::DrqV2Learner>(ac);
}

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> out;
  for (size_t at = 0; at < text.size();) {
    const size_t end = text.find('\n', at);
    const std::string line = text.substr(at, end == std::string::npos ? std::string::npos : end - at);
    if (!line.empty()) out.push_back(line);
    at = end == std::string::npos ? text.size() : end + 1;
  }
  return out;
}

void apply_learner_defaults(Args& a) {
  const std::string learner = a.get_string("learner");
  if (learner == "dagger") {
    for (const auto& [key, value] : dagger_defaults()) {
      if (!a.given(key)) a.set(key, value);
    }
    // frames counts epochs for DAgger (eval.csv's x-axis), so that `hands report` finds its
    // ceil(frames / eval_every) evaluations; check_train_args refuses any other given value.
    if (a.given("frames") && a.get_int("frames") != dagger_epochs(a) && !a.same_value(train_args(), "frames")) {
      throw ArgError("frames", "is derived for learner=dagger (rounds x epochs_per_round = " +
                                   std::to_string(dagger_epochs(a)) + " epochs); set rounds and epochs_per_round instead");
    }
    a.set("frames", std::to_string(dagger_epochs(a)));
    return;
  }
  if (learner == "drqv2") return;
  for (const auto& [key, value] : learner == "drq" ? drq_defaults() : dac_defaults()) {
    if (!a.given(key)) a.set(key, value);
  }
}

namespace {

std::string drq_default_note(const std::string& key) {
  std::string out;
  for (const auto& [k, v] : drq_defaults()) {
    if (k == key) out += "; learner=drq: " + v;
  }
  for (const auto& [k, v] : dac_defaults()) {
    if (k == key) out += "; learner=dac: " + v;
  }
  return out;
}

std::vector<std::string> all_agent_names() {
  std::vector<std::string> out = learn::agent_preset_names();
  for (const std::string& n : learn::dac_preset_names()) {
    if (std::find(out.begin(), out.end(), n) == out.end()) out.push_back(n);
  }
  return out;
}

// The cameras of the run's agent preset, whichever learner's.
std::vector<std::string> agent_cameras(const Args& a) {
  const std::string learner = a.get_string("learner"), name = a.get_string("agent");
  if (learner == "drq") return learn::drq_preset(name).cameras;
  if (learner == "dac") return learn::dac_preset(name).cameras;
  return learn::agent_preset(name, learn::task_regularisers(a.get_string("task"))).cameras;
}

}  // namespace

Args train_args() {
  auto drq = [](const std::string& key) { return drq_default_note(key); };
  std::vector<ArgSpec> keys = {
      task_key(),
      ArgSpec::choice("learner", "drqv2", {"drqv2", "drq", "dagger", "dac"},
                      "drqv2: DrQ-v2 (+ VIB), the Meta-World learner; drq: DrQ (SAC + augmentation), "
                      "the cube-grasping learner; dagger: DAgger with a ResNet-18 against the cube "
                      "suite's scripted expert (agent h+p or 3+p; lr 0.001, eval_every 5 epochs, hidden "
                      "32, feature_dim 64; frames counts epochs); dac: DAC (adversarial imitation of "
                      "demos=FILE with a TD3-like learner, action repeat 1); drq and dac have their own "
                      "defaults of batch, lr, seed_frames, update_every and replay_capacity (each key's "
                      "help names them)"),
      ArgSpec::choice("agent", "h+3+p+vib3", all_agent_names(),
                      "agent preset (learner=drq: h+p, 3+p, h+3+p or p; learner=dagger: h+p or 3+p; "
                      "learner=dac: h, 3 or h+3)"),
      ArgSpec::integer("seed", 1, 0, INT64_MAX, "run seed (envs, init, noise, sampling)"),
      ArgSpec::integer("frames", 6000, 1, int64_t{1} << 40,
                       "env frames to train for (agent steps x 2; learner=dac: agent steps, action repeat 1); "
                       "the paper: frames=2000000"),
      ArgSpec::integer("envs", 4, 1, 256, "envs stepped together (1 = the paper's serial schedule)"),
      ArgSpec::integer("batch", 256, 1, 8192, "update batch size" + drq("batch")),
      ArgSpec::integer("size", 84, 24, 256, "image height and width"),
      ArgSpec::integer("seed_frames", 4000, 0, int64_t{1} << 40,
                       "frames of uniform random actions" + drq("seed_frames")),
      ArgSpec::integer("eval_every", 10000, 0, int64_t{1} << 40,
                       "frames between evaluations (0: only at frame 0 and the end; learner=dagger: "
                       "epochs, default 5)"),
      ArgSpec::integer("eval_episodes", 20, 1, 32,
                       "episodes per evaluation distribution (Meta-World: fixed layouts, seeds 0..n-1; "
                       "cube-grasp: fresh ones each evaluation)"),
      ArgSpec::integer("checkpoint_every", 10000, 0, int64_t{1} << 40,
                       "frames between checkpoints (0: only at the end and on SIGINT/SIGTERM)"),
      ArgSpec::integer("replay_capacity", 0, 0, int64_t{1} << 32,
                       "replay steps (0: the task's, 100000 or 400000; learner=drq: 100000; "
                       "learner=dac: 15000)"),
      ArgSpec::integer("episode_steps", 0, 0, 100000,
                       "agent steps per episode (0: the task's 250; learner=dagger: env steps, 0: the "
                       "task's limit, 40 for cube-grasp)"),
      ArgSpec::integer("update_every", 2, 1, 1000,
                       "agent steps per update, counted over all envs (the paper: 2)" + drq("update_every")),
      ArgSpec::real("lr", 1e-4, 1e-8, 1, "Adam learning rate" + drq("lr")),
      ArgSpec::integer("nstep", 3, 1, 100,
                       "n-step returns of the critic target (both papers: 3; the authors' DrQ code: 1)" +
                           drq("nstep")),
      ArgSpec::integer("feature_dim", 50, 1, 4096,
                       "trunk output (z) size per camera (learner=dagger: the Linear after the ResNet, 64)" +
                           drq("feature_dim")),
      ArgSpec::integer("hidden", 1024, 1, 8192,
                       "actor and critic hidden width (learner=dagger: the two Tanh layers' width, "
                       "default 32 as the paper; the authors' code: 64)" + drq("hidden")),
      ArgSpec::choice("precision", "fp32", {"fp32", "bf16"},
                      "learner arithmetic: fp32, or bf16 operands with fp32 accumulation, master "
                      "weights and Adam (needs AVX512-BF16 or AMX)"),
      ArgSpec::integer("encoder_layers", 4, 1, 8, "conv layers per encoder"),
      ArgSpec::integer("std_steps", 500000, 1, int64_t{1} << 40,
                       "agent steps of the exploration std schedule 1.0 -> 0.1 (learner=drqv2)"),
      ArgSpec::real("beta3", -1, -1, 1e6,
                    "VIB weight on the third-person stream (-1: the task's, Table 8: 10, 500 soccer and "
                    "peg-insert-side-hard; 3'+3+p+vib3: 1); agents with a VIB on camera 3 (learner=drqv2)"),
      ArgSpec::real("beta_h", -1, -1, 1e6,
                    "VIB weight on the hand stream of h+3+p+vibh+vib3 (-1: the task's, 0.1 or 0.001) "
                    "(learner=drqv2)"),
      ArgSpec::choice("aug", "shift", {"shift", "none"},
                      "learner=drq and dac: random shifts of +-4 px (drq: K = M = 2; dac: one each of obs, next obs "
                      "and expert obs), or none (the paper's "
                      "no-augmentation ablation)"),
      ArgSpec::boolean("timeout_terminal", false,
                       "learner=drq: no bootstrap from an episode's last observation, as the authors' "
                       "DrQ code stores its time limits (false: the paper's, always bootstrap)"),
      ArgSpec::real("init_temperature", 0.1, 1e-6, 100, "learner=drq: the SAC temperature's start"),
      ArgSpec::integer("actor_every", 2, 1, 1000,
                       "learner=drq: updates per actor and temperature step; learner=dac: per actor "
                       "step (TD3's delay)"),
      ArgSpec::integer("target_every", 2, 1, 1000, "learner=drq and dac: updates per soft target update"),
      ArgSpec::string("demos", "", "learner=dac: the `hands demos` file to imitate"),
      ArgSpec::real("expl_std", 0.1, 0, 10,
                    "learner=dac: std of the Gaussian exploration noise on the deterministic action "
                    "(TD3's 0.1; the paper does not say)"),
      ArgSpec::real("target_noise", 0.2, 0, 10, "learner=dac: TD3 target policy smoothing std"),
      ArgSpec::real("target_clip", 0.5, 0, 10, "learner=dac: TD3 target policy smoothing clip"),
      ArgSpec::real("gp_weight", 10, 0, 1e6,
                    "learner=dac: gradient penalty weight on interpolated discriminator inputs "
                    "(DAC's 10; 0: none)"),
      ArgSpec::boolean("absorbing", true,
                       "learner=dac: DAC's absorbing state after a terminal (success) transition"),
      ArgSpec::integer("disc_hidden", 128, 1, 8192, "learner=dac: discriminator hidden width (the paper's 128)"),
      ArgSpec::string("run_dir", "",
                      "run directory (default runs/<task>/<agent>/seed<seed>; learner=drq: "
                      "runs/<task>/drq-<agent>/seed<seed>)"),
      ArgSpec::string("resume", "", "continue the run in this directory from its checkpoint"),
      ArgSpec::string("init", "",
                      "start from the parameters in this `hands export` directory (learner=drqv2)"),
      ArgSpec::integer("halt_at", 0, 0, int64_t{1} << 40,
                       "checkpoint and stop at this frame, as a preempted job would (0: never; "
                       "learner=dagger: after this many updates)"),
      ArgSpec::boolean("validation", false,
                       "also evaluate eval_episodes fixed validation layouts of the test distribution (seeds "
                       "1000.., apart from the test layouts 0..): for tuning as the paper tuned beta_3 (hands "
                       "report metric=validation); not in test_success; Meta-World only"),
      ArgSpec::boolean("halt_in_eval", false,
                       "with halt_at: stop halfway through the evaluation due at that frame instead "
                       "(learner=dagger: on its own, halfway through the next evaluation)"),
      ArgSpec::integer("rounds", 6, 1, 1000, "learner=dagger: DAgger rounds (beta_r = (rounds - r) / rounds)"),
      ArgSpec::integer("episodes_per_round", 200, 1, 1000000, "learner=dagger: episodes collected per round"),
      ArgSpec::integer("epochs_per_round", 15, 1, 100000,
                       "learner=dagger: epochs over all rounds' data after each round's collection"),
      ArgSpec::integer("base_width", 64, 1, 512,
                       "learner=dagger: the ResNet-18's stage-1 channels (torchvision: 64)"),
      ArgSpec::integer("halt_at_rows", 0, 0, int64_t{1} << 40,
                       "learner=dagger: checkpoint and stop once the dataset holds this many rows (0: never)"),
      split_key(),
      shift_key(),
      drift_key(),
      threads_key(),
  };
  return Args("train",
              "Trains a DrQ-v2 agent (optionally with the paper's VIB) or, with learner=drq, a DrQ\n"
              "(SAC) agent on one task and evaluates it on 20 fixed train and 20 fixed test layouts\n"
              "(cube-grasp: 20 fresh episodes of every distribution of the shift family, drawn anew\n"
              "each evaluation) at frame 0 and every eval_every frames. learner=drq changes the\n"
              "defaults of batch, lr, seed_frames, update_every and replay_capacity to DrQ's (given\n"
              "keys win).\n"
              "learner=dagger (task=cube-grasp, agent h+p or 3+p) runs DAgger with a ResNet-18\n"
              "instead: rounds of expert/policy rollouts into a memory-mapped dataset, epochs of\n"
              "behaviour cloning, evaluation every eval_every epochs (frames counts epochs).\n"
              "learner=dac imitates the demonstrations of `hands demos` (demos=FILE) with DAC and\n"
              "its own defaults (the paper's Table 6), at action repeat 1.\n"
              "Writes config.txt, train.csv, eval.csv and checkpoint.bin in the run directory.",
              keys);
}

Trainer::Trainer(const Args& given) : args_(given) {
  // Resuming: the run's own config, with the few keys a resumption may change.
  if (!given.get_string("resume").empty()) {
    dir_ = given.get_string("resume");
    const std::string text = read_file((fs::path(dir_) / "config.txt").string());
    Args saved = train_args();
    const std::vector<std::string> words = split_lines(text);
    std::vector<std::string> kept;
    for (const auto& w : words) {
      const std::string key = w.substr(0, w.find('='));
      // A halt is a one-off event of the session that asked for it, never inherited.
      if (key == "halt_at" || key == "halt_in_eval") continue;
      if (!(resumable_key(key) && given.given(key))) kept.push_back(w);
    }
    saved.parse(kept);
    for (const std::string key : {"frames", "threads", "halt_at"}) {
      if (given.given(key)) saved.set(key, std::to_string(given.get_int(key)));
    }
    if (given.given("halt_in_eval")) saved.set("halt_in_eval", given.get_bool("halt_in_eval") ? "true" : "false");
    // Any other key given with the resumption must agree with the run's own (resolved) value.
    for (const std::string& line : split_lines(given.resolved())) {
      const std::string key = line.substr(0, line.find('='));
      if (given.given(key) && !resumable_key(key) && !given.same_value(saved, key)) {
        throw ArgError(key, "cannot change when resuming (the run has " + key + "=" +
                                saved.get_string(key) + ")");
      }
    }
    saved.set("resume", dir_);
    args_ = saved;
  }
  apply_learner_defaults(args_);
  const Args& a = args_;
  const bool drq = a.get_string("learner") == "drq";
  const bool dac = a.get_string("learner") == "dac";
  repeat_ = action_repeat_of(a);
  threads_ = std::make_unique<ThreadLimit>(static_cast<int>(a.get_int("threads")));
  const std::string task = a.get_string("task"), agent_name = a.get_string("agent");
  // Checked before anything is written.
  check_train_args(a);
  if (dir_.empty()) {
    dir_ = a.get_string("run_dir");
    if (dir_.empty()) {
      dir_ = "runs/" + task + "/" + (drq ? "drq-" : dac ? "dac-" : "") + agent_name + "/seed" + std::to_string(a.get_int("seed"));
    }
  }
  n_ = static_cast<int>(a.get_int("envs"));
  size_ = static_cast<int>(a.get_int("size"));
  total_frames_ = a.get_int("frames");
  seed_steps_ = a.get_int("seed_frames") / repeat_;
  update_every_ = a.get_int("update_every");
  eval_every_ = a.get_int("eval_every");
  ckpt_every_ = a.get_int("checkpoint_every");
  halt_at_ = a.get_int("halt_at");
  halt_in_eval_ = a.get_bool("halt_in_eval");
  const uint64_t seed = static_cast<uint64_t>(a.get_int("seed"));

  envs::BatchConfig bc;
  bc.task = task;
  bc.num_envs = n_;
  bc.seed = seed;
  bc.split = parse_split(a);
  bc.episode_steps = static_cast<int>(a.get_int("episode_steps"));
  bc.action_repeat = repeat_;
  bc.drift = a.get_float("drift");
  if (bc.episode_steps == 0 && repeat_ != 2) {
    // The time limit is in env steps: the task's episode at repeat 2, as many env steps here.
    bc.episode_steps = envs::make_task(task)->info().episode_steps * 2 / repeat_;
  }
  {
    const std::unique_ptr<envs::Task> probe = envs::make_task(task);
    eval_dists_ = probe->eval_distributions(a.get_string("shift"));
    if (a.get_bool("validation")) {
      if (probe->fresh_eval()) {
        throw ArgError("validation", task + " draws fresh evaluation layouts every time: it has no fixed test set to hold a "
                                            "validation sample apart from");
      }
      eval_dists_.push_back(envs::validation_distribution());
    }
    // The cube suite trains on its family's train distribution (the split key does not apply).
    if (!probe->shifts().empty()) {
      bc.split = eval_dists_.front().split;
      bc.shift = eval_dists_.front().shift;
    }
  }
  batch_ = std::make_unique<envs::Batch>(bc);
  a_dim_ = batch_->action_dim();
  p_dim_ = batch_->proprio_dim();

  const std::vector<std::string> cam_names = agent_cameras(a);
  std::vector<int> cams;
  for (const auto& c : cam_names) {
    cams.push_back(parse_cameras(batch_->model(), "agent", c).front());
  }
  render::AtlasConfig rc;
  rc.width = rc.height = size_;
  decorate_for(rc, *batch_);
  if (!cams.empty()) atlas_ = std::make_unique<render::Atlas>(batch_->model(), n_, cams, rc);

  // Evaluation: every distribution's batch in one atlas (the cube suite's layouts are replaced
  // before each evaluation; these are evaluation 0's).
  const int ev = static_cast<int>(a.get_int("eval_episodes"));
  const int n_eval = ev * static_cast<int>(eval_dists_.size());
  envs::BatchConfig ec = bc;
  ec.num_envs = ev;
  for (const envs::Distribution& dist : eval_dists_) {
    ec.split = dist.split;
    ec.shift = dist.shift;
    ec.fixed_layouts = envs::eval_layouts(batch_->task(), dist.split, ev, dist.shift, seed, 0, dist.first_layout);
    eval_batches_.push_back(std::make_unique<envs::Batch>(ec));
  }
  const int n_val = eval_dists_.back().first_layout == envs::kValidationFirstLayout ? ev : 0;
  if (!cams.empty()) eval_atlas_ = std::make_unique<render::Atlas>(batch_->model(), n_eval - n_val, cams, rc);
  if (!cams.empty() && n_val > 0) val_atlas_ = std::make_unique<render::Atlas>(batch_->model(), n_val, cams, rc);

  if (dac) {
    const std::string path = a.get_string("demos");
    if (a.get_int("nstep") != 1) throw ArgError("nstep", "learner=dac's TD3 target is 1-step (nstep=1)");
    try {
      demos_ = std::make_unique<learn::Demos>(learn::load_demos(path));
    } catch (const ArgError&) {
      throw;
    } catch (const Error& e) {
      throw ArgError("demos", e.what());
    }
    learn::check_demos(*demos_, path, task, cam_names, size_, size_, stack_, a_dim_, repeat_);
    std::printf("demos: %s, %d episodes (%lld transitions) recorded on %s, training on %s\n", path.c_str(),
                demos_->episodes(), static_cast<long long>(demos_->transitions()), demos_->shift.c_str(),
                eval_dists_.front().name.c_str());
  }
  agent_ = make_learner(a, {p_dim_, a_dim_, stack_, std::max(n_, n_eval), batch_->config().episode_steps},
                        demos_.get());
  if (!a.get_string("init").empty() && a.get_string("resume").empty()) {
    import_agent(dynamic_cast<learn::DrqV2Learner&>(*agent_).agent(), a.get_string("init"));
    std::printf("initialised the agent from %s\n", a.get_string("init").c_str());
  }

  // Everything above only reads; from here on the run directory is written. A sweep re-runs what
  // it finds, so a fresh run refused below (no room for the replay file, say) leaves no directory.
  const bool resuming = !a.get_string("resume").empty();
  const bool made_dir = !resuming && !fs::exists(dir_);
  try {
    fs::create_directories(dir_);
    learn::ReplayConfig replay_cfg;
    replay_cfg.capacity = replay_steps(a);
    replay_cfg.num_envs = n_;
    replay_cfg.cameras = static_cast<int>(cams.size());
    replay_cfg.height = replay_cfg.width = size_;
    replay_cfg.proprio_dim = p_dim_;
    replay_cfg.action_dim = a_dim_;
    replay_cfg.nstep = static_cast<int>(a.get_int("nstep"));
    replay_cfg.slack = replay_slack(ckpt_every_, repeat_, n_, batch_->config().episode_steps);
    std::printf("%s\n", learn::replay_budget(replay_cfg, dir_).c_str());
    replay_ = std::make_unique<learn::Replay>(replay_cfg, (fs::path(dir_) / "replay.bin").string(), resuming);
  } catch (...) {
    replay_.reset();
    if (made_dir) {
      fs::remove_all(dir_);
    } else if (!resuming) {
      fs::remove(fs::path(dir_) / "replay.bin");
    }
    throw;
  }

  act_rng_.reseed(seed, 0x41435400ull);
  sample_rng_.reseed(seed, 0x53414d50ull);
  ep_reward_.assign(n_, 0.0);
  actions_.resize(static_cast<size_t>(std::max(n_, n_eval)) * a_dim_);
  pstack_.resize(static_cast<size_t>(n_) * stack_ * p_dim_);
  ptrs_.resize(static_cast<size_t>(n_) * cams.size() * stack_);
  no_frames_.assign(16, 0);

  const std::vector<std::string> train_cols = {"frame", "step", "episode", "episode_reward",
                                               "success", "fps", "updates", "updates_per_s",
                                               "critic_loss", "actor_loss", "q", "kl", "std",
                                               "wall_s", "alpha", "entropy"};
  const std::vector<std::string> eval_cols = {"frame", "step", "episode", "train_success",
                                              "test_success", "train_reward", "test_reward"};
  // One row per evaluation episode: which fixed layout (split 0 = train, 1 = test), whether it
  // succeeded, its return, the first agent step (from 1) at which it succeeded (-1: never) and
  // its distribution (the line of distributions.txt, from 0; Meta-World: 0 train, 1 test).
  const std::vector<std::string> episode_cols = {"frame", "split", "layout", "success", "reward",
                                                 "first_success_step", "distribution"};
  if (resuming) {
    load_checkpoint();
  } else {
    // A fresh run: never mix with an older run's logs.
    for (const char* f : {"train.csv", "eval.csv", "eval_episodes.csv", "checkpoint.bin"}) fs::remove(fs::path(dir_) / f);
    write_file_atomic((fs::path(dir_) / "config.txt").string(), args_.resolved());
    std::string names;
    for (const envs::Distribution& dist : eval_dists_) names += distribution_line(dist) + "\n";
    write_file_atomic((fs::path(dir_) / "distributions.txt").string(), names);
    // The first observations of every env.
    if (atlas_) atlas_->draw(batch_->data());
    replay_->add(atlas_ ? atlas_->obs() : no_frames_.data(), batch_->proprio(), actions_.data(),
                 batch_->reward(), batch_->first());
    loop_.next_eval = eval_every_ > 0 ? eval_every_ : total_frames_;
    loop_.next_ckpt = ckpt_every_ > 0 ? ckpt_every_ : INT64_MAX;
  }
  train_csv_ = std::make_unique<CsvLog>((fs::path(dir_) / "train.csv").string(), train_cols);
  eval_csv_ = std::make_unique<CsvLog>((fs::path(dir_) / "eval.csv").string(), eval_cols);
  episodes_csv_ = std::make_unique<CsvLog>((fs::path(dir_) / "eval_episodes.csv").string(), episode_cols);
  if (resuming) {
    train_csv_->truncate(csv_bytes_[0]);
    eval_csv_->truncate(csv_bytes_[1]);
    episodes_csv_->truncate(csv_bytes_[2]);
  }
}

// The agent's actions for the training batch: uniform during the seed steps, then the policy
// with exploration noise on the stacks the replay holds (rebuilt by index, never copied).
void Trainer::act(float* actions) {
  if (loop_.agent_steps < seed_steps_) {
    for (int i = 0; i < n_ * a_dim_; ++i) actions[i] = 2.f * act_rng_.uniform() - 1.f;
    return;
  }
  const int c = agent_->num_cameras();
  for (int e = 0; e < n_; ++e) {
    const int64_t seq = replay_->latest(e);
    for (int cam = 0; cam < c; ++cam) {
      for (int f = 0; f < stack_; ++f) {
        ptrs_[(static_cast<size_t>(e) * c + cam) * stack_ + f] = replay_->stack_frame(e, seq, cam, f);
      }
    }
    for (int f = 0; f < stack_; ++f) {
      std::memcpy(&pstack_[(static_cast<size_t>(e) * stack_ + f) * p_dim_],
                  replay_->stack_proprio(e, seq, f), sizeof(float) * p_dim_);
    }
  }
  agent_->act(actions, ptrs_.data(), pstack_.data(), n_, loop_.agent_steps, false,
              static_cast<uint64_t>(loop_.iteration));
}

// 20 fixed train and 20 fixed test layouts (the cube suite: fresh ones of each distribution, keyed
// by the evaluation count), one episode each, acting with the mean. A stop
// signal (or halt_in_eval) abandons it before anything is written and returns false: the run
// checkpoints at once (a Slurm KillWait is 30 s; an evaluation at the paper's sizes takes longer
// on a busy node) and redoes the whole evaluation when it resumes, with the same results, since
// it depends only on the agent's parameters and the evaluation count.
bool Trainer::evaluate() {
  const int ev = eval_batches_.front()->size(), c = agent_->num_cameras();
  const int nd = static_cast<int>(eval_batches_.size()), ne = nd * ev;
  std::vector<mjData*> datas;
  for (int k = 0; k < nd; ++k) {
    envs::Batch& b = *eval_batches_[k];
    // The cube suite draws each evaluation's episodes afresh, keyed by (seed, evaluation index):
    // a resumed run redoing an abandoned evaluation draws the same ones (loop_.evals is saved).
    if (b.task().fresh_eval()) {
      b.set_fixed_layouts(envs::eval_layouts(b.task(), eval_dists_[k].split, ev, eval_dists_[k].shift,
                                             uint64_t(args_.get_int("seed")), loop_.evals));
    }
    b.reset_all();
    datas.insert(datas.end(), b.data(), b.data() + ev);
  }
  FrameStacks stacks(ne, c, stack_, p_dim_, size_, size_);
  const size_t obs_env = static_cast<size_t>(c) * 3 * size_ * size_;
  auto observe = [&](bool first) {
    if (eval_atlas_) eval_atlas_->draw(datas.data());
    if (val_atlas_) val_atlas_->draw(datas.data() + (ne - ev));
    for (int e = 0; e < ne; ++e) {
      const envs::Batch& b = *eval_batches_[e / ev];
      const int i = e % ev;
      const uint8_t* obs = !eval_atlas_ ? no_frames_.data()
                           : val_atlas_ && e >= ne - ev ? val_atlas_->obs() + (e - (ne - ev)) * obs_env
                                                        : eval_atlas_->obs() + e * obs_env;
      stacks.push(e, obs, b.proprio() + static_cast<size_t>(i) * p_dim_, first);
    }
  };
  observe(true);
  EvalTally tally(eval_dists_, ev);
  const int steps = eval_batches_.front()->config().episode_steps;
  const bool halt_here = halt_in_eval_ && halt_at_ > 0 && loop_.agent_steps * repeat_ >= halt_at_;
  for (int t = 0; t < steps; ++t) {
    if (g_signal != 0 || (halt_here && t == steps / 2)) return false;
    // The validation sample (validation=1, last) acts in a call of its own, with noise of its own:
    // the kernels' results for an env can depend on how many envs a call holds (blocking of the
    // remainder rows), and the train and test envs must act exactly as in a run without it.
    const int nv = eval_dists_.back().first_layout == envs::kValidationFirstLayout ? ev : 0;
    agent_->act(actions_.data(), stacks.ptrs.data(), stacks.proprio.data(), ne - nv,
                loop_.agent_steps, true, eval_act_counter(loop_.evals, t));
    if (nv > 0) {
      const size_t e0 = static_cast<size_t>(ne - nv);
      agent_->act(actions_.data() + e0 * a_dim_, stacks.ptrs.data() + e0 * c * stack_,
                  stacks.proprio.data() + e0 * stack_ * p_dim_, nv, loop_.agent_steps, true,
                  eval_act_counter(loop_.evals, t) + (uint64_t{1} << 41));
    }
    for (int k = 0; k < nd; ++k) eval_batches_[k]->step(actions_.data() + static_cast<size_t>(k) * ev * a_dim_);
    observe(false);
    tally.step(eval_batches_, t);
  }
  // Train is distribution 0; eval.csv's test columns average every test distribution (Meta-World
  // has one), eval_episodes.csv has each episode with its distribution.
  const EvalTally::Rates r = tally.finish(double(loop_.agent_steps * repeat_), *episodes_csv_);
  const double test_succ = r.test_success, test_rew = r.test_reward;
  loop_.last_train_eval = r.train_success;
  loop_.last_eval_frame = loop_.agent_steps * repeat_;
  loop_.last_test_success = test_succ;
  loop_.evals += 1;
  eval_csv_->row({double(loop_.agent_steps * repeat_), double(loop_.agent_steps),
                  double(loop_.episodes), r.train_success, test_succ, r.train_reward, test_rew});
  plot_curves(dir_, args_.get_string("task") + " " + args_.get_string("agent") + " seed " +
                        std::to_string(args_.get_int("seed")));
  return true;
}

// Checkpoint and stop, as on a signal (or halt_at); returns the exit code.
int Trainer::stop(const char* where) {
  save_checkpoint();
  std::printf("stopped at %lld frames%s: checkpoint written, resume with hands train resume=%s\n",
              static_cast<long long>(loop_.agent_steps * repeat_), where, dir_.c_str());
  return stop_code(g_signal != 0 ? int(g_signal) : SIGTERM);
}

std::string Trainer::progress_line(double fps, double ups) const {
  const double frames = double(loop_.agent_steps * repeat_);
  auto pct = [](double v) { return v < 0 ? std::string("-") : std::to_string(int(100 * v + 0.5)) + "%"; };
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "frames %s/%s | %.0f FPS | %.2f updates/s | train %s | eval train %s test %s | %s",
                format_count(frames).c_str(), format_count(double(total_frames_)).c_str(), fps, ups,
                pct(loop_.last_train_success).c_str(), pct(loop_.last_train_eval).c_str(),
                pct(loop_.last_test_success).c_str(),
                phase_eta(int64_t(frames), total_frames_, seed_steps_ * repeat_, fps).c_str());
  return buf;
}

void Trainer::log_train(double fps, double ups) {
  double r = 0, s = 0;
  for (size_t i = 0; i < window_reward_.size(); ++i) {
    r += window_reward_[i];
    s += window_success_[i];
  }
  const double k = double(window_reward_.size());
  loop_.last_train_success = s / k;
  const auto& m = last_metrics_;
  train_csv_->row({double(loop_.agent_steps * repeat_), double(loop_.agent_steps),
                   double(loop_.episodes), r / k, s / k, fps, double(loop_.updates), ups,
                   m.critic_loss, m.actor_loss, m.q_mean, m.kl,
                   double(agent_->exploration_std(loop_.agent_steps)), loop_.elapsed, m.alpha, m.entropy});
  window_reward_.clear();
  window_success_.clear();
}

int Trainer::run() {
  std::printf("hands train: %s, %s agent %s, seed %lld, %d envs, %lld frames -> %s\n",
              args_.get_string("task").c_str(), args_.get_string("learner").c_str(),
              args_.get_string("agent").c_str(),
              static_cast<long long>(args_.get_int("seed")), n_,
              static_cast<long long>(total_frames_), dir_.c_str());
  // What computes the update (the environment picks these, so config.txt cannot show them).
  const kernels::Precision prec = kernels::parse_precision(args_.get_string("precision").c_str());
  std::printf("kernels %s, %s, stride-1 convolutions %s\n", kernels::table().name,
              kernels::precision_name(prec), kernels::conv_algo_name(kernels::conv_algo(prec)));
  std::fflush(stdout);
  Progress progress(1.0, stderr, 60.0);
  Stopwatch clock;
  const double elapsed0 = loop_.elapsed;
  const int64_t frames0 = loop_.agent_steps * repeat_, updates0 = loop_.updates;
  // Rates of the current phase only (the seed phase runs ~100x faster than learning, so an
  // average over both would promise too early an end), over its last ~5 minutes (long enough to
  // include the evaluations' cost), sampled once a second.
  struct Sample {
    double t;
    int64_t frames, updates;
  };
  std::deque<Sample> window{{0.0, frames0, updates0}};
  bool learning = loop_.agent_steps >= seed_steps_;
  auto rates = [&](double& fps, double& ups) {
    const double now = clock.seconds();
    const Sample cur{now, loop_.agent_steps * repeat_, loop_.updates};
    if (!learning && loop_.agent_steps >= seed_steps_) {  // the learning phase starts: new window
      learning = true;
      window.assign(1, cur);
    }
    if (now - window.back().t >= 1.0) window.push_back(cur);
    while (window.size() > 2 && now - window[1].t >= 300.0) window.pop_front();
    const Sample& old = window.front();
    const double dt = std::max(1e-9, now - old.t);
    fps = double(cur.frames - old.frames) / dt;
    ups = double(cur.updates - old.updates) / dt;
  };
  // The first evaluation is of the initial policy, at frame 0, as the authors' train_drqv2.py
  // (it evaluates at global_step 0). A resumed run has already logged it; one stopped during it
  // redoes it.
  if (loop_.agent_steps == 0 && loop_.evals == 0) {
    if (!evaluate()) return stop(" (in an evaluation)");
    progress.update(progress_line(0, 0), true);
  }
  // A stop during an evaluation left it undone (next_eval not passed): do it first, where it was due.
  if (loop_.agent_steps * repeat_ >= loop_.next_eval && loop_.agent_steps * repeat_ < total_frames_) {
    if (!evaluate()) return stop(" (in an evaluation)");
    loop_.next_eval += eval_every_ > 0 ? eval_every_ : total_frames_;
  }
  while (loop_.agent_steps * repeat_ < total_frames_) {
    act(actions_.data());
    batch_->step(actions_.data());
    if (atlas_) atlas_->draw(batch_->data());
    replay_->add(atlas_ ? atlas_->obs() : no_frames_.data(), batch_->proprio(), actions_.data(),
                 batch_->reward(), batch_->first(), batch_->terminal());
    loop_.iteration += 1;
    for (int e = 0; e < n_; ++e) {
      if (batch_->first()[e]) continue;  // a reset: no step was taken
      loop_.agent_steps += 1;
      if (loop_.agent_steps > seed_steps_) loop_.update_credit += 1;
      ep_reward_[e] += batch_->reward()[e];
      if (batch_->done()[e]) {
        loop_.episodes += 1;
        window_reward_.push_back(ep_reward_[e]);
        window_success_.push_back(batch_->episode_success()[e]);
        ep_reward_[e] = 0;
      }
    }
    while (loop_.update_credit >= update_every_) {
      const learn::LearnerMetrics m = agent_->update(*replay_, sample_rng_, loop_.agent_steps, loop_.updates);
      const double actor_loss = last_metrics_.actor_loss, entropy = last_metrics_.entropy;
      last_metrics_ = m;
      if (!m.actor_step) {  // logged as of the last actor step
        last_metrics_.actor_loss = actor_loss;
        last_metrics_.entropy = entropy;
      }
      loop_.updates += 1;
      loop_.update_credit -= update_every_;
    }
    loop_.elapsed = elapsed0 + clock.seconds();
    double fps = 0, ups = 0;
    rates(fps, ups);
    if (!window_reward_.empty()) log_train(fps, ups);
    const int64_t frames = loop_.agent_steps * repeat_;
    // An abandoned evaluation (a stop signal, halt_in_eval) falls through to the checkpoint below.
    if (frames >= loop_.next_eval && evaluate()) {
      loop_.next_eval += eval_every_ > 0 ? eval_every_ : total_frames_;
      progress.update(progress_line(fps, ups), true);
    }
    progress.update(progress_line(fps, ups));
    const bool halt = halt_at_ > 0 && frames >= halt_at_;
    // Due by frames, or because the replay's slack is used up (episodes the task ended early).
    const bool slack_due = replay_->slack() > 0 && loop_.iteration - ckpt_iteration_ >= replay_->slack();
    if (frames >= loop_.next_ckpt || slack_due || g_signal != 0 || halt) {
      while (loop_.next_ckpt <= frames) loop_.next_ckpt += ckpt_every_ > 0 ? ckpt_every_ : INT64_MAX / 2;
      if (g_signal != 0 || halt) {
        progress.finish();
        return stop("");
      }
      save_checkpoint();
    }
  }
  // The last evaluation covers the final frames unless one just ran.
  // (The loop's evaluation can land past next_eval, on the last iteration too: compare frames.)
  if (loop_.evals == 0 || loop_.last_eval_frame != loop_.agent_steps * repeat_) {
    if (!evaluate()) {
      progress.finish();
      return stop(" (in the last evaluation)");
    }
  }
  save_checkpoint();
  double fps = 0, ups = 0;
  rates(fps, ups);
  progress.update(progress_line(fps, ups), true);
  progress.finish();
  const std::string summary =
      "frames=" + std::to_string(loop_.agent_steps * repeat_) + "\nupdates=" +
      std::to_string(loop_.updates) + "\nepisodes=" + std::to_string(loop_.episodes) +
      "\neval_train_success=" + std::to_string(loop_.last_train_eval) +
      "\neval_test_success=" + std::to_string(loop_.last_test_success) +
      "\nwall_seconds=" + std::to_string(loop_.elapsed) + "\n";
  write_file_atomic((fs::path(dir_) / "summary.txt").string(), summary);
  std::printf("done: %s", summary.c_str());
  return 0;
}

void Trainer::save_checkpoint() {
  // Everything the checkpoint points into is on disk first: the replay's pages and the logs'
  // rows (a crash of the machine, not only of the process, leaves them as long as it counts).
  replay_->flush();
  train_csv_->sync();
  eval_csv_->sync();
  episodes_csv_->sync();
  ckpt_iteration_ = loop_.iteration;
  CheckpointFile ck;
  ck.set("config", args_.resolved());
  {
    ByteWriter w;
    w.put(loop_);
    w.put(act_rng_.state());
    w.put(sample_rng_.state());
    w.put_vector(ep_reward_);
    w.put_vector(window_reward_);
    w.put_vector(window_success_);
    w.put(last_metrics_);
    w.put<uint64_t>(train_csv_->bytes());
    w.put<uint64_t>(eval_csv_->bytes());
    w.put<uint64_t>(episodes_csv_->bytes());
    ck.set("loop", std::move(w.bytes()));
  }
  {
    ByteWriter w;
    batch_->save(w);
    ck.set("batch", std::move(w.bytes()));
  }
  {
    ByteWriter w;
    const auto st = replay_->state();
    w.put_vector(st.written);
    w.put_vector(st.episode_start);
    ck.set("replay", std::move(w.bytes()));
  }
  {
    ByteWriter w;
    for (learn::ParamStore* ps : agent_->stores()) {
      w.put<int64_t>(ps->step());
      w.put_array(ps->params(), ps->size());
      w.put_array(ps->adam_m(), ps->size());
      w.put_array(ps->adam_v(), ps->size());
    }
    ck.set("agent", std::move(w.bytes()));
  }
  ck.write((fs::path(dir_) / "checkpoint.bin").string());
}

void Trainer::load_checkpoint() {
  const std::string path = (fs::path(dir_) / "checkpoint.bin").string();
  const CheckpointFile ck = CheckpointFile::read(path);
  {
    ByteReader r(ck.get("loop"), path + " [loop]");
    loop_ = r.get<TrainLoop>();
    act_rng_.set_state(r.get<Rng::State>());
    sample_rng_.set_state(r.get<Rng::State>());
    r.get_array(ep_reward_.data(), ep_reward_.size());
    window_reward_ = r.get_vector<double>();
    window_success_ = r.get_vector<double>();
    last_metrics_ = r.get<learn::LearnerMetrics>();
    csv_bytes_[0] = r.get<uint64_t>();
    csv_bytes_[1] = r.get<uint64_t>();
    csv_bytes_[2] = r.get<uint64_t>();
  }
  {
    ByteReader r(ck.get("batch"), path + " [batch]");
    batch_->load(r);
  }
  {
    ByteReader r(ck.get("replay"), path + " [replay]");
    learn::Replay::State st;
    st.written = r.get_vector<int64_t>();
    st.episode_start = r.get_vector<int64_t>();
    replay_->restore(st);
    std::string why;
    if (!replay_->window_intact(&why)) {
      throw Error(path + ": the replay no longer holds the data this checkpoint counts: " + why +
                  "; the run cannot resume exactly (start it again without resume=)");
    }
  }
  ckpt_iteration_ = loop_.iteration;
  {
    ByteReader r(ck.get("agent"), path + " [agent]");
    for (learn::ParamStore* ps : agent_->stores()) {
      ps->set_step(r.get<int64_t>());
      r.get_array(ps->params(), ps->size());
      r.get_array(ps->adam_m(), ps->size());
      r.get_array(ps->adam_v(), ps->size());
    }
    if (!r.done()) throw Error(path + ": agent section has extra data (another agent?)");
  }
  std::printf("resumed %s at %lld frames (%lld updates)\n", dir_.c_str(),
              static_cast<long long>(loop_.agent_steps * repeat_),
              static_cast<long long>(loop_.updates));
}

int train(const Args& args) {
  // learner=dagger has its own loop (tools/dagger.cpp); a resumption finds the learner in the
  // run's config.txt.
  bool dagger = args.get_string("learner") == "dagger";
  if (!args.get_string("resume").empty() && !args.given("learner")) {
    const fs::path cfg = fs::path(args.get_string("resume")) / "config.txt";
    if (fs::exists(cfg)) {
      for (const std::string& line : split_lines(read_file(cfg.string()))) dagger = dagger || line == "learner=dagger";
    }
  }
  if (dagger) return train_dagger(args);
  // Installed before the (seconds-long) setup, so that a stop signal arriving then is remembered
  // and honoured at the first step instead of killing the process (USR1's default action).
  g_signal = 0;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGUSR1, on_signal);
  Trainer trainer(args);
  return trainer.run();
}

uint64_t eval_act_counter(int64_t eval_index, int t) {
  return (uint64_t{1} << 40) + uint64_t(eval_index) * 100000 + uint64_t(t);
}

RunPolicy load_run_policy(const std::string& dir, int max_act_batch) {
  const fs::path cfg = fs::path(dir) / "config.txt", ckpt = fs::path(dir) / "checkpoint.bin";
  if (!fs::is_regular_file(cfg)) throw Error("no run directory at " + dir + " (" + cfg.string() + " is missing)");
  if (!fs::is_regular_file(ckpt)) throw Error(dir + ": no checkpoint.bin (the run has not checkpointed yet)");
  RunPolicy p;
  p.config = train_args();
  p.config.parse(split_lines(read_file(cfg.string())));
  const Args& a = p.config;
  const std::string learner = a.get_string("learner");
  if (learner == "dagger") {
    throw Error(dir + ": learner=dagger runs keep their ResNet in dagger.bin; only the RL learners "
                      "(drqv2, drq, dac) load as a policy");
  }
  const std::string task = a.get_string("task");
  const envs::TaskInfo info = envs::make_task(task)->info();
  p.cameras = agent_cameras(a);
  p.size = static_cast<int>(a.get_int("size"));
  p.proprio_dim = info.proprio_dim;
  p.action_dim = info.action_dim;
  p.action_repeat = action_repeat_of(a);
  // As the trainer's batches: the time limit in env steps is the task's episode at repeat 2.
  p.episode_steps = static_cast<int>(a.get_int("episode_steps"));
  if (p.episode_steps == 0) {
    p.episode_steps = p.action_repeat != 2 ? info.episode_steps * 2 / p.action_repeat : info.episode_steps;
  }
  if (learner == "dac") {
    // Acting never reads the demonstrations; the agent wants some to be built: one step of blank
    // frames of the run's cameras and sizes.
    p.demos = std::make_unique<learn::Demos>();
    learn::Demos& d = *p.demos;
    d.task = task;
    d.cameras = p.cameras;
    d.height = d.width = p.size;
    d.action_dim = p.action_dim;
    d.action_repeat = p.action_repeat;
    const std::vector<uint8_t> frames(2 * p.cameras.size() * d.frame_bytes(), 0);
    const std::vector<float> acts(static_cast<size_t>(p.action_dim), 0.f);
    d.add_episode(frames.data(), acts.data(), 1, false, false);
    d.index();
  }
  p.eval_distributions = static_cast<int>(envs::make_task(task)->eval_distributions(a.get_string("shift")).size());
  p.max_act_batch = max_act_batch > 0 ? max_act_batch
                                      : static_cast<int>(std::max(a.get_int("envs"), a.get_int("eval_episodes") *
                                                                                          p.eval_distributions));
  p.learner = make_learner(a, {p.proprio_dim, p.action_dim, p.frame_stack, p.max_act_batch, p.episode_steps},
                           p.demos.get());
  const CheckpointFile ck = CheckpointFile::read(ckpt.string());
  {
    ByteReader r(ck.get("loop"), ckpt.string() + " [loop]");
    const TrainLoop loop = r.get<TrainLoop>();
    p.agent_steps = loop.agent_steps;
    p.evals = loop.evals;
  }
  {
    // As Trainer::load_checkpoint: per store its Adam step, parameters and moments.
    ByteReader r(ck.get("agent"), ckpt.string() + " [agent]");
    for (learn::ParamStore* ps : p.learner->stores()) {
      ps->set_step(r.get<int64_t>());
      r.get_array(ps->params(), ps->size());
      r.get_array(ps->adam_m(), ps->size());
      r.get_array(ps->adam_v(), ps->size());
    }
    if (!r.done()) throw Error(ckpt.string() + ": agent section has extra data (another agent?)");
  }
  return p;
}

void check_train_args(const Args& a) {
  // A key the chosen learner does not read is refused rather than silently ignored (compared
  // with the default, since a resumed run's config.txt gives every key).
  const Args defaults = train_args();
  const std::string learner = a.get_string("learner");
  const bool drq = learner == "drq", dac = learner == "dac";
  for (const auto& [key, readers] : learner_keys()) {
    if (std::find(readers.begin(), readers.end(), learner) != readers.end()) continue;
    if (!a.same_value(defaults, key)) {
      std::string who;
      for (const std::string& r : readers) who += (who.empty() ? "learner=" : " or learner=") + r;
      throw ArgError(key, "is a " + who + " key (this run has learner=" + learner + ")");
    }
  }
  if (a.get_string("precision") == "bf16" && !kernels::bf16_supported(kernels::table())) {
    throw ArgError("precision", std::string("bf16 needs AVX512-BF16 or AMX; the ") +
                                    kernels::table().name + " kernels this process uses have no bf16 path");
  }
  // HANDS_CONV / HANDS_CONV_BF16 are read once, on first use: read them now, so a bad value is
  // refused before the run directory exists.
  kernels::conv_algo(kernels::Precision::fp32);
  kernels::conv_algo(kernels::Precision::bf16);
  if (learner == "dagger") {
    if (a.get_string("task") != "cube-grasp") {
      throw ArgError("task", "learner=dagger trains against the cube suite's scripted expert: task=cube-grasp (this run has task=" +
                                 a.get_string("task") + ")");
    }
    if (a.get_string("agent") != "h+p" && a.get_string("agent") != "3+p") {
      throw ArgError("agent", "learner=dagger has one camera per policy: h+p or 3+p (this run has agent=" +
                                  a.get_string("agent") + ")");
    }
    if (!a.same_value(defaults, "frames") && a.get_int("frames") != dagger_epochs(a)) {
      throw ArgError("frames", "is derived for learner=dagger (rounds x epochs_per_round = " +
                                   std::to_string(dagger_epochs(a)) + " epochs); set rounds and epochs_per_round instead");
    }
    return;
  }
  if (drq) {
    const auto names = learn::drq_preset_names();
    if (std::find(names.begin(), names.end(), a.get_string("agent")) == names.end()) {
      learn::drq_preset(a.get_string("agent"));  // throws the ArgError naming the presets
    }
  }
  if (dac) {
    const auto names = learn::dac_preset_names();
    if (std::find(names.begin(), names.end(), a.get_string("agent")) == names.end()) {
      learn::dac_preset(a.get_string("agent"));  // throws the ArgError naming the presets
    }
    if (a.get_string("demos").empty()) {
      throw ArgError("demos", "learner=dac imitates demonstrations: give demos=FILE (record it with `hands demos`)");
    }
    // The file itself is read (and checked) when the run starts: a sweep is expanded, and its
    // runs checked, before the demonstrations it names are recorded.
  } else if (!drq && !a.same_value(defaults, "agent")) {
    const auto names = learn::agent_preset_names();
    if (std::find(names.begin(), names.end(), a.get_string("agent")) == names.end()) {
      learn::agent_preset(a.get_string("agent"), {});  // throws the ArgError naming the presets
    }
  }
  for (const char* key : {"beta3", "beta_h"}) {
    const double v = a.get_float(key);
    if (v < 0 && v != -1) throw ArgError(key, "must be >= 0, or -1 for the task's weight");
  }
  if (!a.get_string("init").empty() && a.get_string("resume").empty()) {
    const fs::path manifest = fs::path(a.get_string("init")) / "manifest.json";
    if (!fs::is_regular_file(manifest)) {
      throw ArgError("init", "no `hands export` directory at " + a.get_string("init") + " (" +
                                 manifest.string() + " is missing)");
    }
  }
}

std::string phase_eta(int64_t frames, int64_t total_frames, int64_t seed_frames, double fps) {
  if (!(fps > 0)) return "ETA ?";
  if (frames < seed_frames && seed_frames < total_frames) {
    return "seed phase ends in " + format_duration(double(seed_frames - frames) / fps) +
           ", ETA ? (learning rate not measured yet)";
  }
  return "ETA " + format_duration(double(std::max<int64_t>(0, total_frames - frames)) / fps);
}

uint64_t train_memory_bytes(const Args& a) {
  if (a.get_string("learner") == "dagger") return dagger_memory_bytes(a);
  learn::ReplayConfig rc;
  rc.capacity = replay_steps(a);
  rc.num_envs = static_cast<int>(a.get_int("envs"));
  rc.cameras = static_cast<int>(agent_cameras(a).size());
  rc.height = rc.width = static_cast<int>(a.get_int("size"));
  rc.proprio_dim = 16;  // upper bounds; the frames dominate
  rc.action_dim = 5;
  const int episode_steps = static_cast<int>(a.get_int("episode_steps"));
  rc.slack = replay_slack(a.get_int("checkpoint_every"), action_repeat_of(a), rc.num_envs,
                          episode_steps > 0 ? episode_steps : 1);
  return learn::Replay::file_bytes(rc);
}

}  // namespace hands::tools
