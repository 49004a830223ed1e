// The learning test: on a reduced reach-hard, the agent that sees the third-person camera
// (3+p) learns to reach the goal on both sides, while the agent without images (p) cannot do
// better than committing to one side — so the pixels are what it learns from.
//
// reach-hard's train layouts put the goal at one of two points (coin flip, left or right of the
// hand, 0.25 away); the hand camera never sees it and proprioception carries no hint of the
// side, so a blind agent succeeds at most on the side it commits to: 11 of the 20 fixed train
// layouts (seeds 0..19) have the goal on the right, so 55 %. 30-step episodes are too short to
// visit both goals (the expert needs ~12 steps for one side; a sweep would need ~40).
//
// The reduced configuration (also in README, "Learning test"): 32x32 images, batch 64, hidden
// 256, lr 3e-4, 2000 seed frames, std schedule over 4000 agent steps, one update per agent step,
// 30-step episodes, 40 000 frames, evaluation every 5 000 frames on the 20 fixed train and 20
// fixed test layouts. The criterion is the paper's "reaches": the best evaluation of the run.
// Same seed and config give the same run for any thread count, so on a given kernel set this
// test is not flaky. Seed outcomes differ (README, "Learning test", has the per-seed table).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/csv.hpp"
#include "learn/kernels/kernels.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

std::vector<std::string> reduced_reach_hard(const std::string& agent, const std::string& dir) {
  return {"task=reach-hard", "agent=" + agent,  "seed=1",           "frames=40000",
          "seed_frames=2000", "batch=64",        "hidden=256",       "size=32",
          "lr=3e-4",          "std_steps=4000",  "eval_every=5000",  "eval_episodes=20",
          "episode_steps=30", "update_every=1",  "envs=4",           "replay_capacity=40000",
          "checkpoint_every=0", "run_dir=" + dir};
}

// Trains `words` into `dir` and returns the best train-layout success over the run's
// evaluations, printing them under `name`.
double train_best_success(const std::string& name, const fs::path& dir, const std::vector<std::string>& words) {
  Args a = train_args();
  a.parse(words);
  EXPECT_EQ(train(a), 0);
  const auto ev = read_csv_columns((dir / "eval.csv").string());
  double best = 0;
  for (size_t i = 0; i < ev.at("frame").size(); ++i) {
    std::printf("%s: frame %6.0f  train success %3.0f%%  test success %3.0f%%\n", name.c_str(),
                ev.at("frame")[i], 100 * ev.at("train_success")[i], 100 * ev.at("test_success")[i]);
    best = std::max(best, ev.at("train_success")[i]);
  }
  std::fflush(stdout);
  return best;
}

// Best train-layout success over the run's evaluations; prints the evaluations.
double best_train_success(const std::string& agent, std::vector<std::string> extra = {},
                          const std::string& seed = "1", const std::string& suffix = "") {
  std::string name = agent + (seed == "1" ? "" : "_seed" + seed);
  for (const auto& w : extra) name += "_" + w;
  name += suffix;
  const fs::path dir = fs::temp_directory_path() / ("hands_learning_" + name);
  fs::remove_all(dir);
  auto words = reduced_reach_hard(agent, dir.string());
  for (auto& w : words) {
    if (w == "seed=1") w = "seed=" + seed;
  }
  words.insert(words.end(), extra.begin(), extra.end());
  return train_best_success(name, dir, words);
}

}  // namespace

TEST(Learning, ThirdPersonAgentReachesBothGoals) {
  EXPECT_GE(best_train_success("3+p"), 0.8) << "3+p should reach >= 80% train success";
}

TEST(Learning, BlindAgentCannotTellTheSide) {
  EXPECT_LE(best_train_success("p"), 0.6) << "p (no images) should stay <= 60% train success";
}

// The same thresholds with bf16 operands (fp32 accumulation, master weights and Adam).
TEST(Learning, ThirdPersonAgentReachesBothGoalsInBf16) {
  if (!kernels::bf16_supported(kernels::table())) GTEST_SKIP() << "no bf16 kernels on this CPU";
  // Seed 1, as fp32. With reach-hard's success radius of 0.0575 (2026-12-24, the authors' 3.5 cm
  // in xy) bf16 seeds 1 and 3 reach 100 % at 10k frames and seed 2 commits to one side (55 % from
  // 10k to 40k); with the 0.06 radius before, seed 1 committed (45 %) and seed 2 reached 100 %
  // (2026-12-15; README, "Learning test"). Which bf16 seed commits to a side flips with small
  // changes: bf16 learning is less reliable here than fp32 on one seed, and the default precision
  // stays fp32.
  EXPECT_GE(best_train_success("3+p", {"precision=bf16"}, "1"), 0.8);
}

// The bf16 case once more with Winograd F(4x4) for the forward and input gradient of convs 2-4
// (HANDS_CONV_BF16=winograd4; not the bf16 default: ~1.05x per update for ~6-11x the bf16 error,
// and it fails the bf16 golden update's tolerances; README "bf16 Winograd"). Learning at this
// scale is unaffected.
TEST(Learning, ThirdPersonAgentReachesBothGoalsInBf16Winograd) {
  if (!kernels::bf16_supported(kernels::table()) || !kernels::table().wino4_fwd_bf16) {
    GTEST_SKIP() << "no bf16 Winograd kernels on this CPU";
  }
  const kernels::ConvAlgo before = kernels::conv_algo(kernels::Precision::bf16);
  kernels::set_conv_algo(kernels::ConvAlgo::winograd4, kernels::Precision::bf16);
  const double best = best_train_success("3+p", {"precision=bf16"}, "2", "_winograd4");
  kernels::set_conv_algo(before, kernels::Precision::bf16);
  EXPECT_GE(best, 0.8);
}

TEST(Learning, BlindAgentCannotTellTheSideInBf16) {
  if (!kernels::bf16_supported(kernels::table())) GTEST_SKIP() << "no bf16 kernels on this CPU";
  EXPECT_LE(best_train_success("p", {"precision=bf16"}), 0.6);
}

// ---- DrQ (SAC, learner=drq) ------------------------------------------------------------------
//
// The same reduced reach-hard with DrQ's own settings where they fit the reduction (lr 1e-3,
// one update per agent step, temperature from 0.1) at batch 32 and 17 500 frames, so that a case
// stays within ~5 minutes on 2 cores. Not on cube grasping: there DrQ stays at 0-5 % for tens of
// thousands of frames at any size a CI case affords (README); on reach-hard the hand camera never
// sees the goal, so the agent that
// can see it is 3+p (h+p cannot), and p is the blind one. Own run directories
// (hands_learning_drq_*), apart from the DrQ-v2 cases'.

namespace {

double drq_best_train_success(const std::string& agent) {
  const fs::path dir = fs::temp_directory_path() / ("hands_learning_drq_" + agent);
  fs::remove_all(dir);
  const std::vector<std::string> words = {
      "learner=drq",      "task=reach-hard",   "agent=" + agent,    "seed=1",
      "frames=17500",     "seed_frames=2000",  "batch=32",          "hidden=256",
      "size=32",          "eval_every=2500",   "eval_episodes=20",  "episode_steps=30",
      "envs=4",           "replay_capacity=20000", "checkpoint_every=0", "run_dir=" + dir.string()};
  return train_best_success("drq " + agent, dir, words);
}

}  // namespace

TEST(LearningDrq, ThirdPersonAgentReachesBothGoals) {
  EXPECT_GE(drq_best_train_success("3+p"), 0.8) << "drq 3+p should reach >= 80% train success";
}

TEST(LearningDrq, BlindAgentCannotTellTheSide) {
  EXPECT_LE(drq_best_train_success("p"), 0.6) << "drq p (no images) should stay <= 60% train success";
}

// ---- DAgger (learner=dagger, cube-grasp) -----------------------------------------------------
//
// The paper's six rounds and beta schedule at a reduced size: 20 episodes per round, 15 epochs
// per round (90 in all), 32 x 32 hand-camera images, a ResNet-18 of base width 8, batch 32,
// lr 2e-3, evaluation every 15 epochs on 10 fixed layouts of the height family's train
// distribution (and its tests), stochastic actions. Measured 2026-12-19 (seed 1, AVX2 kernels,
// load average ~7 on the 2 cores): eval train success 0 0 30 50 20 80 %, test 0 8 38 43 53 70 %,
// 2 min 33 s wall. Criterion: the best train evaluation >= 50 %.

TEST(LearningDagger, HandCameraPolicyGraspsTheCube) {
  const fs::path dir = fs::temp_directory_path() / ("hands_learning_dagger_h+p_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const std::vector<std::string> words = {
      "task=cube-grasp",      "learner=dagger",      "agent=h+p",          "shift=height",
      "seed=1",               "size=32",             "base_width=8",       "rounds=6",
      "episodes_per_round=20", "epochs_per_round=15", "batch=32",          "lr=0.002",
      "eval_every=15",        "eval_episodes=10",    "envs=4",             "run_dir=" + dir.string()};
  EXPECT_GE(train_best_success("dagger h+p", dir, words), 0.5) << "dagger h+p should reach >= 50% train success";
  fs::remove_all(dir);
}

}  // namespace hands::tools
