// `hands train` end to end at a tiny size: exact resume after a preemption, identical results for
// 1 and 2 threads, refusal of corrupt checkpoints, and the CSVs a run writes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "envs/task.hpp"
#include "tools/commands.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hands_train_" + name);
  fs::remove_all(p);
  return p.string();
}

std::vector<std::string> tiny(const std::string& dir) {
  return {"task=reach-hard",     "agent=h+3+p+vib3",  "frames=480",          "seed_frames=160",
          "eval_every=240",      "eval_episodes=2",   "episode_steps=20",    "envs=2",
          "batch=8",             "size=32",           "hidden=16",           "feature_dim=6",
          "replay_capacity=800", "checkpoint_every=0", "run_dir=" + dir};
}

int run(std::vector<std::string> words) {
  Args a = train_args();
  a.parse(words);
  return train(a);
}

// A 320-frame run stopped at frame 200 as a preempted job would be (checkpoint, exit 143).
int run_halted(const std::string& dir) {
  auto words = tiny(dir);
  words[2] = "frames=320";
  words.push_back("halt_at=200");
  return run(words);
}

std::string agent_params(const std::string& dir) {
  return CheckpointFile::read((fs::path(dir) / "checkpoint.bin").string()).get("agent");
}

}  // namespace

TEST(Train, WritesLogsAndResumesExactly) {
  const std::string straight = fresh_dir("straight"), halted = fresh_dir("halted");
  ASSERT_EQ(run(tiny(straight)), 0);
  auto words = tiny(halted);
  words.push_back("halt_at=240");
  EXPECT_EQ(run(words), 143);  // stopped as a preempted job: checkpoint written
  EXPECT_TRUE(fs::exists(fs::path(halted) / "checkpoint.bin"));
  ASSERT_EQ(run({"resume=" + halted}), 0);

  const std::string eval = read_file((fs::path(straight) / "eval.csv").string());
  EXPECT_EQ(eval, read_file((fs::path(halted) / "eval.csv").string()));
  EXPECT_EQ(read_file((fs::path(straight) / "eval_episodes.csv").string()),
            read_file((fs::path(halted) / "eval_episodes.csv").string()));
  EXPECT_EQ(agent_params(straight), agent_params(halted));
  // Header + evaluations at 0 (the initial policy, as the authors), 240 and 480 frames.
  EXPECT_EQ(std::count(eval.begin(), eval.end(), '\n'), 4) << eval;
  const auto ev = read_csv_columns((fs::path(straight) / "eval.csv").string());
  EXPECT_EQ(ev.at("frame"), (std::vector<double>{0, 240, 480})) << eval;
  EXPECT_EQ(ev.at("step").front(), 0) << eval;
  // Each evaluation writes one row per layout and split (2 + 2) to eval_episodes.csv.
  const std::string episodes = read_file((fs::path(straight) / "eval_episodes.csv").string());
  EXPECT_EQ(std::count(episodes.begin(), episodes.end(), '\n'), 1 + 3 * 4) << episodes;
  const std::string train = read_file((fs::path(straight) / "train.csv").string());
  EXPECT_EQ(train.rfind("frame,step,episode,episode_reward,success,fps", 0), 0u);
  EXPECT_GE(std::count(train.begin(), train.end(), '\n'), 5);
  EXPECT_TRUE(fs::exists(fs::path(straight) / "config.txt"));
  EXPECT_TRUE(fs::exists(fs::path(straight) / "summary.txt"));
  // learning_curves.png through PLplot: a PNG of the default figure size (IHDR at bytes 16..23).
  const std::string png = read_file((fs::path(straight) / "learning_curves.png").string());
  ASSERT_GT(png.size(), 24u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  auto be32 = [&](size_t at) {
    return (uint32_t(uint8_t(png[at])) << 24) | (uint32_t(uint8_t(png[at + 1])) << 16) |
           (uint32_t(uint8_t(png[at + 2])) << 8) | uint32_t(uint8_t(png[at + 3]));
  };
  EXPECT_EQ(be32(16), 800u);
  EXPECT_EQ(be32(20), 450u);
}

// A stop that arrives during an evaluation abandons it (checkpoint at once, within a Slurm
// KillWait) and the resumed run redoes it: same logs, same parameters as a run never stopped.
TEST(Train, StopDuringAnEvaluationRedoesIt) {
  const std::string straight = fresh_dir("eval_straight");
  ASSERT_EQ(run(tiny(straight)), 0);
  for (const std::string halt : {"240", "480"}) {  // an evaluation mid-run, and the last one
    const std::string dir = fresh_dir("eval_halted_" + halt);
    auto words = tiny(dir);
    words.push_back("halt_at=" + halt);
    words.push_back("halt_in_eval=1");
    EXPECT_EQ(run(words), 143);
    const std::string partial = read_file((fs::path(dir) / "eval.csv").string());
    // Header, the frame-0 evaluation, and (halted in the last one) the evaluation at 240.
    EXPECT_EQ(std::count(partial.begin(), partial.end(), '\n'), halt == "240" ? 2 : 3) << partial;
    ASSERT_EQ(run({"resume=" + dir}), 0);
    EXPECT_EQ(read_file((fs::path(straight) / "eval.csv").string()), read_file((fs::path(dir) / "eval.csv").string()))
        << halt;
    EXPECT_EQ(read_file((fs::path(straight) / "eval_episodes.csv").string()),
              read_file((fs::path(dir) / "eval_episodes.csv").string()))
        << halt;
    EXPECT_EQ(agent_params(straight), agent_params(dir)) << halt;
  }
}

TEST(Train, SameResultsForOneAndTwoThreads) {
  const std::string one = fresh_dir("t1"), two = fresh_dir("t2");
  auto a = tiny(one), b = tiny(two);
  a.push_back("threads=1");
  b.push_back("threads=2");
  a[2] = b[2] = "frames=320";
  ASSERT_EQ(run(a), 0);
  ASSERT_EQ(run(b), 0);
  EXPECT_EQ(read_file((fs::path(one) / "eval.csv").string()),
            read_file((fs::path(two) / "eval.csv").string()));
  EXPECT_EQ(agent_params(one), agent_params(two));
}

TEST(Train, RefusesCorruptOrTruncatedCheckpoints) {
  const std::string dir = fresh_dir("corrupt");
  ASSERT_EQ(run_halted(dir), 143);
  const fs::path ck = fs::path(dir) / "checkpoint.bin";
  std::string bytes = read_file(ck.string());
  const std::string good = bytes;
  bytes[bytes.size() / 2] ^= 0x5a;
  write_file_atomic(ck.string(), bytes);
  try {
    run({"resume=" + dir});
    FAIL() << "a corrupt checkpoint was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("corrupt"), std::string::npos) << e.what();
  }
  write_file_atomic(ck.string(), good.substr(0, good.size() / 3));
  EXPECT_THROW(run({"resume=" + dir}), Error);
  // The intact checkpoint still resumes.
  write_file_atomic(ck.string(), good);
  EXPECT_EQ(run({"resume=" + dir}), 0);
}

// checkpoint_every=0 gives the replay no slack: a checkpoint (here a preemption's) whose window
// later steps overwrote — what a kill -9 long after it leaves — is refused with one line instead
// of resuming on data from the run's own future; so is a log shorter than its checkpoint says.
TEST(Train, RefusesAResumeWhoseReplayWindowWasOverwritten) {
  const std::string dir = fresh_dir("overwritten");
  auto words = tiny(dir);
  words[12] = "replay_capacity=100";  // 50 steps per env, wrapped long before frame 240
  words.push_back("halt_at=240");
  ASSERT_EQ(run(words), 143);
  const fs::path ck = fs::path(dir) / "checkpoint.bin";
  const std::string at_240 = read_file(ck.string());
  ASSERT_EQ(run({"resume=" + dir}), 0);  // 60 more steps per env: past the 50-step window
  write_file_atomic(ck.string(), at_240);  // as if killed at 480 without a checkpoint after 240
  try {
    run({"resume=" + dir});
    FAIL() << "a resume on an overwritten replay window was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot resume exactly"), std::string::npos) << e.what();
  }
  // With the replay intact but eval.csv cut short (rows the checkpoint counts are gone).
  const std::string dir2 = fresh_dir("short_log");
  auto w2 = tiny(dir2);
  w2.push_back("halt_at=240");
  ASSERT_EQ(run(w2), 143);
  const fs::path eval = fs::path(dir2) / "eval.csv";
  const std::string rows = read_file(eval.string());
  write_file_atomic(eval.string(), rows.substr(0, rows.size() - 10));
  try {
    run({"resume=" + dir2});
    FAIL() << "a log shorter than its checkpoint was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("eval.csv"), std::string::npos) << e.what();
  }
}

// validation=1 (issue 26): a third distribution, 2 fixed layouts of the test distribution from
// seed 1000, evaluated in its own atlas and act call, so train and test are exactly those of a
// run without it; it is not in test_success. Refused where evaluations are fresh (the cube suite).
TEST(Train, ValidationLayoutsLeaveTrainAndTestUnchanged) {
  const std::string plain = fresh_dir("val_plain"), with = fresh_dir("val_with");
  ASSERT_EQ(run(tiny(plain)), 0);
  auto words = tiny(with);
  words.push_back("validation=true");
  ASSERT_EQ(run(words), 0);
  EXPECT_EQ(read_file((fs::path(plain) / "eval.csv").string()), read_file((fs::path(with) / "eval.csv").string()));
  const std::string dists = read_file((fs::path(with) / "distributions.txt").string());
  EXPECT_EQ(dists.rfind("train\ntest\nvalidation validation (", 0), 0u) << dists;
  const auto p = read_csv_columns((fs::path(plain) / "eval_episodes.csv").string());
  const auto w = read_csv_columns((fs::path(with) / "eval_episodes.csv").string());
  std::vector<double> kept_reward, val_layouts;
  for (size_t i = 0; i < w.at("frame").size(); ++i) {
    if (w.at("distribution")[i] != 2) kept_reward.push_back(w.at("reward")[i]);
  }
  EXPECT_EQ(kept_reward, p.at("reward"));
  EXPECT_EQ(w.at("frame").size(), p.at("frame").size() * 3 / 2);
  // The validation layouts are not the test layouts.
  const auto val = envs::fixed_layouts(*envs::make_task("reach-hard"), envs::Split::Test, 2, "", envs::kValidationFirstLayout);
  const auto test = envs::fixed_layouts(*envs::make_task("reach-hard"), envs::Split::Test, 2);
  EXPECT_NE(val[0].pos[0], test[0].pos[0]);
  EXPECT_NE(val[1].pos[0], test[1].pos[0]);
  // hands report metric=validation pools the validation layouts; a run without them is refused.
  auto report = [](const std::vector<std::string>& report_words) {
    for (const Command& c : commands()) {
      if (c.name != "report") continue;
      Args a = c.make_args();
      a.parse(report_words);
      return c.run(a);
    }
    throw Error("no report command");
  };
  const std::string out = fresh_dir("val_report");
  ASSERT_EQ(report({"runs=" + with, "metric=validation", "out=" + out}), 0);
  EXPECT_NE(read_file((fs::path(out) / "report.md").string()).find("## Validation success (%)"), std::string::npos);
  try {
    report({"runs=" + plain, "metric=validation", "out=" + fresh_dir("val_report2")});
    FAIL() << "metric=validation on a run without validation layouts was accepted";
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "metric");
  }
  // The cube suite has no fixed test set to hold a sample apart from.
  std::vector<std::string> cube = {"task=cube-grasp", "learner=drq", "agent=h+p", "validation=true",
                                   "run_dir=" + fresh_dir("val_cube")};
  try {
    run(cube);
    FAIL() << "validation=1 on the cube suite was accepted";
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "validation");
  }
}

// A sweep re-runs what it finds, so a refused run must leave nothing: no run directory, no
// replay file. (init= used to be checked after both were made, and the replay is GiBs at the
// paper's sizes.)
TEST(Train, RefusedRunLeavesNothingBehind) {
  const std::string dir = fresh_dir("refused");
  auto words = tiny(dir);
  words.push_back("init=/nonexistent");
  try {
    run(words);
    FAIL() << "init=/nonexistent was accepted";
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "init") << e.what();
  }
  EXPECT_FALSE(fs::exists(dir));
  // An existing run directory (a sweep's, say) keeps what it had and gets no replay file.
  fs::create_directories(dir);
  write_file_atomic((fs::path(dir) / "attempts.log").string(), "start attempt=1\n");
  EXPECT_THROW(run(words), ArgError);
  EXPECT_TRUE(fs::exists(fs::path(dir) / "attempts.log"));
  EXPECT_FALSE(fs::exists(fs::path(dir) / "replay.bin"));
  EXPECT_FALSE(fs::exists(fs::path(dir) / "config.txt"));
}

TEST(Train, ResumeRefusesChangedKeys) {
  const std::string dir = fresh_dir("keys");
  ASSERT_EQ(run_halted(dir), 143);
  try {
    run({"resume=" + dir, "agent=h+p"});
    FAIL();
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "agent");
  }
  // Any key that changes what is computed, not only the run's identity.
  try {
    run({"resume=" + dir, "lr=0.003"});
    FAIL();
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "lr");
  }
  // Giving a key with the run's own value is fine (the run's default lr, spelled differently).
  EXPECT_EQ(run({"resume=" + dir, "lr=1e-4", "halt_at=240"}), 143);
}

}  // namespace hands::tools

namespace hands::tools {

// Parameters only (step, params, m, v per store -> params per store).
std::vector<std::vector<float>> params_of(const std::string& dir) {
  const std::string bytes = agent_params(dir);
  ByteReader r(bytes, "agent");
  std::vector<std::vector<float>> out;
  while (!r.done()) {
    r.get<int64_t>();
    out.push_back(r.get_vector<float>());
    r.get_vector<float>();
    r.get_vector<float>();
  }
  return out;
}

TEST(Train, ExportThenInitStartsFromTheSameParameters) {
  const std::string first = fresh_dir("export_src"), second = fresh_dir("export_dst");
  const std::string exported = fresh_dir("export_npy");
  auto words = tiny(first);
  words[2] = "frames=320";
  ASSERT_EQ(run(words), 0);
  for (const auto& c : commands()) {
    if (c.name == "export") {
      Args a = c.make_args();
      a.parse({"run=" + first, "out=" + exported});
      ASSERT_EQ(c.run(a), 0);
    }
  }
  ASSERT_TRUE(fs::exists(fs::path(exported) / "manifest.json"));
  // frames = seed_frames: no update runs, so the checkpoint holds the imported parameters.
  auto again = tiny(second);
  again[2] = "frames=160";
  again.push_back("init=" + exported);
  ASSERT_EQ(run(again), 0);
  EXPECT_EQ(params_of(first), params_of(second));
}

}  // namespace hands::tools

// ---- learner=drq ----------------------------------------------------------------------------------

namespace hands::tools {

namespace {

std::vector<std::string> tiny_drq(const std::string& dir) {
  return {"learner=drq",         "task=reach-hard",    "agent=h+p",        "frames=480",
          "seed_frames=160",     "eval_every=240",     "eval_episodes=2",  "episode_steps=20",
          "envs=2",              "batch=8",            "size=32",          "hidden=16",
          "feature_dim=6",       "replay_capacity=800", "checkpoint_every=0", "run_dir=" + dir};
}

std::string config_value(const std::string& dir, const std::string& key) {
  const std::string text = read_file((fs::path(dir) / "config.txt").string());
  const size_t at = text.find("\n" + key + "=");
  if (at == std::string::npos) return "";
  const size_t from = at + key.size() + 2;
  return text.substr(from, text.find('\n', from) - from);
}

}  // namespace

// A DrQ run stopped at frame 240 (halt_at, as a preempted job) and resumed writes the same logs
// and ends with the same parameters, Adam moments and temperature as one never stopped; and the
// same for 1 and 2 threads.
TEST(TrainDrq, ResumesExactlyAndIsThreadIndependent) {
  const std::string straight = fresh_dir("drq_straight"), halted = fresh_dir("drq_halted");
  const std::string two = fresh_dir("drq_two");
  auto a = tiny_drq(straight);
  a.push_back("threads=1");
  ASSERT_EQ(run(a), 0);
  auto words = tiny_drq(halted);
  words.push_back("halt_at=240");
  EXPECT_EQ(run(words), 143);
  ASSERT_EQ(run({"resume=" + halted}), 0);
  for (const char* f : {"eval.csv", "eval_episodes.csv"}) {
    EXPECT_EQ(read_file((fs::path(straight) / f).string()), read_file((fs::path(halted) / f).string())) << f;
  }
  EXPECT_EQ(agent_params(straight), agent_params(halted));
  auto b = tiny_drq(two);
  b.push_back("threads=2");
  ASSERT_EQ(run(b), 0);
  EXPECT_EQ(read_file((fs::path(straight) / "eval.csv").string()), read_file((fs::path(two) / "eval.csv").string()));
  EXPECT_EQ(agent_params(straight), agent_params(two));
  // The training log carries the temperature and the policy's entropy; the temperature moved.
  const auto tr = read_csv_columns((fs::path(straight) / "train.csv").string());
  ASSERT_FALSE(tr.at("alpha").empty());
  EXPECT_GT(tr.at("alpha").back(), 0.0);
  EXPECT_NE(tr.at("alpha").back(), 0.1);
  EXPECT_NE(tr.at("entropy").back(), 0.0);
  // 6 stores per camera set: encoder_h, actor, critic, encoder_h_target, critic_target, log_alpha.
  EXPECT_EQ(params_of(straight).size(), 6u);
}

// learner=drq brings DrQ's defaults for the keys not given (and config.txt records them); given
// keys win; aug=none and the authors' 1-step / terminal-timeout settings run.
TEST(TrainDrq, LearnerDefaultsAndAblationKeys) {
  const std::string dir = fresh_dir("drq_defaults");
  std::vector<std::string> words;
  for (const auto& w : tiny_drq(dir)) {
    if (w.rfind("batch=", 0) != 0 && w.rfind("seed_frames=", 0) != 0) words.push_back(w);
  }
  words[3] = "frames=100";
  ASSERT_EQ(run(words), 0);
  EXPECT_EQ(config_value(dir, "batch"), "128");
  EXPECT_EQ(config_value(dir, "lr"), "0.001");
  EXPECT_EQ(config_value(dir, "seed_frames"), "2000");
  EXPECT_EQ(config_value(dir, "update_every"), "1");
  EXPECT_EQ(config_value(dir, "learner"), "drq");
  // DrQ-v2 keeps its own.
  const std::string v2 = fresh_dir("drqv2_defaults");
  auto w2 = tiny(v2);
  w2[2] = "frames=100";
  ASSERT_EQ(run(w2), 0);
  EXPECT_EQ(config_value(v2, "lr"), "0.0001");
  EXPECT_EQ(config_value(v2, "update_every"), "2");
  EXPECT_EQ(config_value(v2, "learner"), "drqv2");

  const std::string abl = fresh_dir("drq_ablation");
  auto w3 = tiny_drq(abl);
  w3[3] = "frames=320";
  for (const char* k : {"aug=none", "nstep=1", "timeout_terminal=1", "lr=0.0003"}) w3.push_back(k);
  ASSERT_EQ(run(w3), 0);
  EXPECT_EQ(config_value(abl, "aug"), "none");
  EXPECT_EQ(config_value(abl, "lr"), "0.0003");
  EXPECT_EQ(config_value(abl, "nstep"), "1");
}

// An evaluation that lands past its due frame on the run's last iteration is the final one: it
// is not repeated (4 frames per iteration with 2 envs; eval_every=250 lands at 252, the end).
// Before, eval.csv got the row at 252 twice.
TEST(Train, LastEvaluationIsNotRepeated) {
  const std::string dir = fresh_dir("last_eval");
  auto words = tiny(dir);
  words[2] = "frames=250";
  words[4] = "eval_every=250";
  ASSERT_EQ(run(words), 0);
  const auto ev = read_csv_columns((fs::path(dir) / "eval.csv").string());
  EXPECT_EQ(ev.at("frame"), (std::vector<double>{0, 252}));
}

// Keys the chosen learner does not read, and agents it has no preset for, are refused naming the
// key, before anything is written.
TEST(TrainDrq, RefusesKeysOfTheOtherLearner) {
  const std::string dir = fresh_dir("drq_refused");
  auto expect_refused = [&](std::vector<std::string> words, const std::string& key) {
    try {
      run(words);
      ADD_FAILURE() << key << " was accepted";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), key) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir)) << key;
  };
  auto w = tiny_drq(dir);
  w.push_back("std_steps=1000");
  expect_refused(w, "std_steps");
  w = tiny_drq(dir);
  w[2] = "agent=h+3+p+vib3";
  expect_refused(w, "agent");
  auto v2 = tiny(dir);
  v2.push_back("aug=none");
  expect_refused(v2, "aug");
  v2 = tiny(dir);
  v2.push_back("init_temperature=0.5");
  expect_refused(v2, "init_temperature");
  w = tiny_drq(dir);
  w.push_back("beta3=1");
  expect_refused(w, "beta3");
  v2 = tiny(dir);
  v2.push_back("beta_h=-0.5");  // -1 (the task's) or >= 0
  expect_refused(v2, "beta_h");
}

}  // namespace hands::tools

namespace hands::tools {

// The cube suite's evaluations (CUBE.md section 6): fresh episodes at every evaluation, the same
// for 1 and 2 threads; the distractor family's distractors-mix (its training set, evaluated again
// as the authors' DrQ did) is marked in distributions.txt and left out of test_success and
// test_reward. The agent never updates here (seed_frames = frames), so two evaluations differ
// only by their layouts.
TEST(Train, CubeEvaluationsDrawFreshEpisodesAndLeaveTheMixOut) {
  auto words = [](const std::string& dir, int threads) {
    return std::vector<std::string>{"learner=drq",  "task=cube-grasp",  "shift=distractors", "agent=h+p",
                                    "frames=80",    "seed_frames=80",   "eval_every=40",     "eval_episodes=3",
                                    "envs=2",       "batch=8",          "size=32",           "hidden=16",
                                    "feature_dim=6", "replay_capacity=800", "checkpoint_every=0",
                                    "threads=" + std::to_string(threads), "run_dir=" + dir};
  };
  const std::string one = fresh_dir("cube_eval_one"), two = fresh_dir("cube_eval_two");
  ASSERT_EQ(run(words(one, 1)), 0);
  ASSERT_EQ(run(words(two, 2)), 0);
  for (const char* f : {"eval.csv", "eval_episodes.csv", "distributions.txt"}) {
    EXPECT_EQ(read_file((fs::path(one) / f).string()), read_file((fs::path(two) / f).string())) << f;
  }
  const std::string names = read_file((fs::path(one) / "distributions.txt").string());
  EXPECT_EQ(names.substr(0, names.find('\n')), "distractors-mix");
  EXPECT_NE(names.find("\ndistractors-mix in-distribution"), std::string::npos) << names;
  const auto ev = read_csv_columns((fs::path(one) / "eval.csv").string());
  const auto ep = read_csv_columns((fs::path(one) / "eval_episodes.csv").string());
  ASSERT_EQ(ev.at("frame"), (std::vector<double>{0, 40, 80}));
  // Per evaluation: test_reward = the mean over distributions 1..6 (not 7, the mix).
  for (size_t e = 0; e < ev.at("frame").size(); ++e) {
    std::vector<double> sum(8, 0), count(8, 0);
    for (size_t r = 0; r < ep.at("frame").size(); ++r) {
      if (ep.at("frame")[r] != ev.at("frame")[e]) continue;
      const size_t k = size_t(ep.at("distribution")[r]);
      sum[k] += ep.at("reward")[r];
      count[k] += 1;
    }
    double ood = 0, all = 0;
    for (size_t k = 1; k < 8; ++k) {
      ASSERT_EQ(count[k], 3) << k;
      if (k < 7) ood += sum[k] / 3 / 6;
      all += sum[k] / 3 / 7;
    }
    EXPECT_NEAR(ev.at("test_reward")[e], ood, 1e-3);
    EXPECT_GT(std::abs(ood - all), 1e-3) << "the mix's rewards differ from the others'";
  }
  // Fresh layouts: the unchanged agent scores differently on each evaluation's train episodes.
  std::vector<double> first, second;
  for (size_t r = 0; r < ep.at("frame").size(); ++r) {
    if (ep.at("distribution")[r] != 0) continue;
    (ep.at("frame")[r] == 0 ? first : ep.at("frame")[r] == 40 ? second : first).push_back(ep.at("reward")[r]);
  }
  ASSERT_EQ(second.size(), 3u);
  EXPECT_NE(std::vector<double>(first.begin(), first.begin() + 3), second);
}

}  // namespace hands::tools
