// The bookkeeping of one evaluation pass shared by `hands train` and the DAgger loop: one episode
// per layout over D batches (distribution 0 = train, then each test distribution) of `per_batch`
// envs each. An episode that ended early (the cube suite ends at success) is not followed into
// the next one its batch starts.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "core/csv.hpp"
#include "envs/batch.hpp"

namespace hands::tools {

// distributions.txt's line for a distribution: its name, then (for a test distribution that is
// not out of distribution) a note that it is evaluated but left out of test_success.
inline std::string distribution_line(const envs::Distribution& d) {
  if (d.first_layout == envs::kValidationFirstLayout) {
    return d.name + " validation (the test distribution's layouts from seed " + std::to_string(d.first_layout) +
           ", not in test_success; hands report metric=validation)";
  }
  return d.split == envs::Split::Test && !d.ood ? d.name + " in-distribution (evaluated, not in test_success)" : d.name;
}

class EvalTally {
 public:
  // `dists`: the batches' distributions, train first; the test columns average those marked ood
  // (the cube suite's distractors-mix, its family's training set, is evaluated but not counted).
  EvalTally(const std::vector<envs::Distribution>& dists, int per_batch)
      : nd_(int(dists.size())), ev_(size_t(per_batch)), reward_(size_t(nd_) * ev_, 0.0), first_success_(reward_.size(), -1),
        over_(reward_.size(), 0), won_(reward_.size(), 0) {
    for (const envs::Distribution& d : dists) counted_.push_back(d.ood ? 1 : 0);
  }

  // After step t (0-based) of every batch: the rewards and outcomes of the unfinished episodes.
  void step(const std::vector<std::unique_ptr<envs::Batch>>& batches, int t) {
    for (size_t e = 0; e < reward_.size(); ++e) {
      if (over_[e]) continue;
      const envs::Batch& b = *batches[e / ev_];
      const size_t i = e % ev_;
      reward_[e] += b.reward()[i];
      if (first_success_[e] < 0 && b.success()[i]) first_success_[e] = t + 1;
      won_[e] = b.episode_success()[i];
      over_[e] = b.done()[i];
    }
  }

  // Writes each episode's row (frame, split, layout, success, reward, first_success_step,
  // distribution) to `episodes` and returns the train success and mean reward, and the test ones
  // averaged over the out-of-distribution test distributions (0 when there is none).
  struct Rates {
    double train_success, test_success, train_reward, test_reward;
  };
  Rates finish(double frame, CsvLog& episodes) const {
    std::vector<double> succ(nd_, 0), rew(nd_, 0);
    const double n = static_cast<double>(ev_);
    for (size_t e = 0; e < reward_.size(); ++e) {
      const int k = static_cast<int>(e / ev_);
      succ[k] += won_[e];
      rew[k] += reward_[e];
      episodes.row({frame, double(k > 0), static_cast<double>(e % ev_), double(won_[e]), reward_[e],
                    double(first_success_[e]), double(k)});
    }
    Rates r{succ[0] / n, 0.0, rew[0] / n, 0.0};
    int tests = 0;
    for (int k = 1; k < nd_; ++k) tests += counted_[k];
    for (int k = 1; k < nd_; ++k) {
      if (!counted_[k]) continue;
      r.test_success += succ[k] / n / tests;
      r.test_reward += rew[k] / n / tests;
    }
    return r;
  }

 private:
  int nd_;
  size_t ev_;  // envs per batch
  std::vector<double> reward_;
  std::vector<int> first_success_;
  std::vector<uint8_t> over_, won_;
  std::vector<uint8_t> counted_;  // (D) 1: in the test columns
};

}  // namespace hands::tools
