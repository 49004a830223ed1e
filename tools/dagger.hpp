// `hands train learner=dagger`: DAgger with the ResNet-18 policy of the cube-grasping study
// (issue 16; ../shared/docs/CUBE.md section 6).
//
// Rounds r = 0..rounds-1: collect episodes_per_round episodes on the training distribution, at
// every step executing the scripted expert's action with probability beta_r = (rounds - r) /
// rounds (1, 5/6, ..., 1/6; never 0) and otherwise a sample of the policy's Gaussian (eval-mode
// BatchNorm, clipped to [-1, 1]); every visited state is stored with the clean expert action in
// a memory-mapped dataset in the run directory. Then epochs_per_round epochs of behaviour cloning
// over every round's rows (shuffled, drop_last, Adam), loss = NLL - 1e-3 entropy. Every
// eval_every epochs: eval_episodes fixed layouts on the training distribution and on each test
// distribution of the shift family, stochastic actions.
//
// Logs: eval.csv and eval_episodes.csv in the RL trainer's format, whose `frame` column (and the
// config's frames / eval_every) counts EPOCHS for this learner (step = dataset rows, episode =
// episodes collected, at the time of the evaluation); train.csv one row per epoch.
// One env step per action (the authors' DAgger has no action repeat): 40 steps per episode.
#pragma once
#include <cstdint>
#include <string>

#include "core/args.hpp"

namespace hands::tools {

// The aggregated dataset: a file of `capacity` rows (image (H, W, 3) uint8, then proprio and
// expert action floats), sized and allocated up front. The count of valid rows lives in the
// header and is written only after the rows it covers are synced (commit), so a crash leaves at
// worst uncommitted rows past the count, never a count that covers unwritten rows.
class DaggerDataset {
 public:
  struct Dims {
    int64_t capacity = 0;
    int height = 0, width = 0, proprio = 0, action = 0;
  };
  // Creates `path` (reopen false; refused with ArgError naming the need and the free space if
  // the disk cannot hold it) or reopens it, checking that it matches dims and holds at least
  // `need_rows` committed rows.
  DaggerDataset(const std::string& path, const Dims& dims, bool reopen, int64_t need_rows = 0);
  ~DaggerDataset();
  DaggerDataset(const DaggerDataset&) = delete;
  DaggerDataset& operator=(const DaggerDataset&) = delete;

  static uint64_t file_bytes(const Dims& d);
  const Dims& dims() const { return d_; }
  uint8_t* image(int64_t row) const;  // (H, W, 3)
  float* floats(int64_t row) const;   // proprio (P) then action (A)
  // Syncs every row written so far and records `rows` as valid in the header.
  void commit(int64_t rows);
  int64_t committed() const;

 private:
  std::string path_;
  Dims d_;
  uint64_t bytes_ = 0;
  int fd_ = -1;
  uint8_t* base_ = nullptr;
};

// The dataset file a learner=dagger run of these keys maps (bytes).
uint64_t dagger_dataset_bytes(const Args& args);
// That file plus the network's activations and parameters (an estimate), for a scheduler's
// memory request.
uint64_t dagger_memory_bytes(const Args& args);

// Runs (or resumes) a learner=dagger run; the exit codes of train().
int train_dagger(const Args& args);

}  // namespace hands::tools
