// learn::Replay — the DrQ-v2 replay buffer for a batch of envs, backed by a memory-mapped file.
//
// Each env owns a ring of `capacity / num_envs` time steps. A time step holds one uint8 frame per
// camera (3, H, W), the proprioception, and — once the env has acted on it — the action taken and
// the reward that followed. Frames are stored once: a stack of `frame_stack` frames is rebuilt by
// index (the episode's first frame repeated before its start), never copied. A transition sampled
// at step t is (o_t, a_t, r_t + g r_t+1 + g^2 r_t+2, o_t+3) within one episode; time limits never
// end an episode's bootstrapping (Meta-World has no terminal states). A terminal observation (an
// episode the task ended, e.g. the cube suite's success) ends the n-step window early: from
// step t with a terminal at t + k (k <= n), the transition is (o_t, a_t, r_t + ... + g^(k-1)
// r_t+k-1, o_t+k) with discount 0, so the last actions before a success are sampled too.
//
// The file (header + rings) lives in the run directory, so a restarted run finds its data; the
// cursors (how much each ring holds) are part of the trainer's checkpoint (state()/restore()).
//
// Checkpoints stay valid until the next one. Steps written after a checkpoint (and before a
// kill -9) stay in the file, so each env's ring has `slack` physical slots beyond its logical
// size: the logical window [written - ring, written) is what is sampled, but step `seq` lives in
// slot seq % (ring + slack), so the next `slack` steps after a checkpoint land in slots outside
// the window the checkpoint recorded. A trainer checkpoints at least every `slack` agent steps
// (per env) and a resumed run finds exactly the data it had. Every slot records its seq, so a
// resume whose window was overwritten anyway (a run allowed more steps between checkpoints than
// its slack) is detected (window_intact()) instead of sampling data from its own future.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/rng.hpp"

namespace hands::learn {

struct ReplayConfig {
  int64_t capacity = 100000;  // time steps over all envs
  int num_envs = 1;
  int cameras = 2;
  int height = 84, width = 84;
  int proprio_dim = 4;
  int action_dim = 4;
  int frame_stack = 3;
  int nstep = 3;
  float discount = 0.99f;
  // Physical slots per env beyond the logical ring (the steps a trainer may write between two
  // checkpoints); never changes what is sampled. On reopen the file's own slack is used.
  int64_t slack = 0;
};

// Where one sampled transition's data lives. Frame pointers point into the mapped file.
struct ReplaySample {
  int env = 0;
  int64_t seq = 0;  // the time step t within the env's stream
};

class Replay {
 public:
  // Creates (or, with `reopen`, reopens) the backing file at `path`; throws if the disk cannot
  // hold it, naming the sizes.
  Replay(const ReplayConfig& config, const std::string& path, bool reopen = false);
  ~Replay();
  Replay(const Replay&) = delete;
  Replay& operator=(const Replay&) = delete;

  // Bytes the backing file needs for `config`.
  static uint64_t file_bytes(const ReplayConfig& config);

  // Records one agent step of the whole batch. For env e: if first[e], a new episode starts with
  // this observation; otherwise prev_actions[e] and rewards[e] complete the env's last time step
  // and the observation is appended after it; terminal[e] (optional) marks that observation as
  // terminal (envs::Batch::terminal(): the task ended the episode, not the time limit).
  void add(const uint8_t* frames,        // (N, C, 3, H, W)
           const float* proprio,         // (N, P)
           const float* prev_actions,    // (N, A)
           const float* rewards,         // (N)
           const uint8_t* first,         // (N)
           const uint8_t* terminal = nullptr);  // (N)

  // Transitions that can be sampled now (over all envs).
  int64_t size() const;
  // Draws `batch` transitions uniformly (with replacement) over every sampleable transition.
  void sample(Rng& rng, int batch, ReplaySample* out) const;

  // The frame of camera `cam` that stack position k (0 = oldest) of step `seq` of env `env`
  // shows: the step itself for k = frame_stack - 1, earlier steps before it, clamped to the
  // episode's first step.
  const uint8_t* stack_frame(int env, int64_t seq, int cam, int k) const;  // (3, H, W)
  const float* proprio(int env, int64_t seq) const;                       // (P)
  // The proprioception at stack position k of step `seq`, clamped like stack_frame.
  const float* stack_proprio(int env, int64_t seq, int k) const;          // (P)
  const float* action(int env, int64_t seq) const;                        // (A)
  // r_t + g r_t+1 + ... over the transition's rewards (nstep, fewer before a terminal), and its
  // bootstrap discount: g^nstep, or 0 when next_seq is a terminal observation.
  float nstep_reward(int env, int64_t seq) const;
  float discount(int env, int64_t seq) const;
  float bootstrap_discount() const { return bootstrap_; }  // g^nstep
  bool terminal(int env, int64_t seq) const;  // the observation of step seq is terminal
  // The seq of the first step of the episode step `seq` belongs to (seq - episode_first is the
  // agent step within the episode).
  int64_t episode_first(int env, int64_t seq) const;
  // The transition's next observation: seq + nstep, or the terminal step before it.
  int64_t next_seq(int env, int64_t seq) const;

  // Cursors, for checkpoints: per env, steps written so far and the current episode's start.
  struct State {
    std::vector<int64_t> written, episode_start;
  };
  State state() const { return {written_, episode_start_}; }
  void restore(const State& s);
  // After restore(): whether every step the restored cursors count still holds its own data (no
  // step written after the checkpoint has reached the window). Names the first env that fails.
  bool window_intact(std::string* why = nullptr) const;

  // The newest step of env `env` (the observation the env is about to act on).
  int64_t latest(int env) const { return written_[env] - 1; }
  // Writes the mapped pages to the file (before a checkpoint names these cursors).
  void flush() const;

  const ReplayConfig& config() const { return config_; }
  const std::string& path() const { return path_; }
  int64_t ring() const { return ring_; }    // logical steps per env (what is sampled)
  int64_t slack() const { return slack_; }  // physical steps per env beyond ring()

 private:
  struct Step;  // the fixed-size part of a time step (see replay.cpp)
  uint8_t* slot(int env, int64_t seq) const;
  Step* step(int env, int64_t seq) const;
  float* floats(int env, int64_t seq) const;  // (P + A): proprio, then action
  int64_t stack_seq(int env, int64_t seq, int k) const;
  bool sampleable(int env, int64_t seq) const;
  int64_t stored_begin(int env) const;  // oldest seq still in the ring

  ReplayConfig config_;
  std::string path_;
  int fd_ = -1;
  uint8_t* base_ = nullptr;
  uint64_t bytes_ = 0;
  int64_t ring_ = 0;         // logical steps per env
  int64_t slack_ = 0;        // physical slots per env beyond ring_
  int64_t phys_ = 0;         // ring_ + slack_: slots per env
  size_t frame_bytes_ = 0;   // 3 * H * W
  size_t slot_bytes_ = 0;    // one time step, aligned
  float bootstrap_ = 0;
  std::vector<int64_t> written_;        // (N) steps written per env
  std::vector<int64_t> episode_start_;  // (N) seq of the current episode's first step
};

// Fills `replay` with `steps` uniformly random steps per env — frames, proprioception in
// [-0.5, 0.5), actions in [-1, 1), rewards in [0, 10) — for tests, benchmarks and exports that
// need data without a simulator. Every env starts an episode at step 0; env 0 also at each step
// listed in `env0_restarts`.
void fill_random(Replay& replay, Rng& rng, int steps, const std::vector<int>& env0_restarts = {});

// A human-readable memory budget for a replay configuration and the machine it runs on.
std::string replay_budget(const ReplayConfig& config, const std::string& dir);

}  // namespace hands::learn
