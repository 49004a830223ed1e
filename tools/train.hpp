// The DrQ-v2 training loop behind `hands train`: a batch of envs acting (uniform random actions
// for the seed frames, then the agent's noisy policy), every frame rendered into the replay, one
// update per 2 agent steps counted over all envs, evaluation on the 20 fixed train and 20 fixed
// test layouts with the mean action, CSV logs, checkpoints (every K frames and on SIGINT/SIGTERM)
// and exact resume.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/args.hpp"
#include "learn/agents/learner.hpp"
#include "learn/replay/demos.hpp"

namespace hands::tools {

// The keys of `hands train`.
Args train_args();

// The non-empty lines of a text (a config.txt's "key=value" lines), for train and dagger.
std::vector<std::string> split_lines(const std::string& text);

// Runs (or resumes) a training run; returns the process exit code: 0 done, 128 + signal (130
// SIGINT, 143 SIGTERM, 138 SIGUSR1) when stopped by a signal after writing a checkpoint (143 for
// halt_at). Everything is checked before the run directory is written: a refused fresh run leaves
// no directory (nor replay file) behind.
int train(const Args& args);

// learner=drq: sets the keys whose default is the learner's (batch, lr, seed_frames,
// update_every) to DrQ's where they were not given; nothing for learner=drqv2.
void apply_learner_defaults(Args& args);

// The checks of a run's keys that need more than each key's own range (bf16 kernels present, an
// init= directory that holds an export); throws ArgError naming the key. train() runs them first.
void check_train_args(const Args& args);

// The end of the progress line: the ETA from the current phase's frame rate; during the seed
// phase (random actions, no updates) only when that phase ends, since its rate says nothing
// about learning's.
std::string phase_eta(int64_t frames, int64_t total_frames, int64_t seed_frames, double fps);

// The replay file a run of these keys maps (bytes), for a scheduler's memory request
// (learner=dagger: its dataset file plus an estimate of the network's memory).
uint64_t train_memory_bytes(const Args& args);

// What a learner is built for besides the run's keys.
struct LearnerShape {
  int proprio_dim = 0, action_dim = 0, frame_stack = 3;
  int max_act_batch = 64;  // most envs act() is called for at once
  int episode_steps = 0;   // agent steps per episode (learner=drq reads it)
};

// The RL learner (drqv2, drq or dac) a run's keys describe, freshly initialised; learner=dac
// needs its demonstrations. The one factory of the trainer and of load_run_policy.
std::unique_ptr<learn::Learner> make_learner(const Args& a, const LearnerShape& shape,
                                             const learn::Demos* demos);

// The noise stream of evaluation `eval_index` (0-based, as counted by the run) at its step t:
// the VIB agents sample z with it even when acting with the mean.
uint64_t eval_act_counter(int64_t eval_index, int t);

// A run's policy as its evaluation acts (the Python module's hands.Policy): the learner of its
// config.txt with the parameters of its checkpoint.bin.
struct RunPolicy {
  Args config{"train", "", {}};       // the run's resolved keys
  std::unique_ptr<learn::Learner> learner;
  std::unique_ptr<learn::Demos> demos;  // learner=dac: a one-step placeholder (acting never reads it)
  std::vector<std::string> cameras;     // the agent's cameras, in its order
  int frame_stack = 3, size = 84, proprio_dim = 0, action_dim = 0;
  int action_repeat = 2, episode_steps = 0;  // of the run's batches (episode_steps resolved)
  int eval_distributions = 2;                // the evaluation's (Meta-World: train, test)
  int max_act_batch = 0;                     // the most envs the learner acts for at once
  int64_t agent_steps = 0, evals = 0;        // of the checkpoint: evals = evaluations done
};
// max_act_batch 0: the trainer's, max(envs, eval_episodes x distributions). Throws hands::Error
// naming the directory or file when it is not a checkpointed RL run.
RunPolicy load_run_policy(const std::string& dir, int max_act_batch = 0);

}  // namespace hands::tools
