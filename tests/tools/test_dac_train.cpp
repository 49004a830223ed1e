// `hands demos` and `hands train learner=dac` end to end at a tiny size (real MuJoCo, real
// rendering): the demonstrations a run imitates, exact resume after a preemption, identical
// results for 1 and 2 threads, and the refusals of a bad demos= file or of keys DAC does not read.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "learn/replay/demos.hpp"
#include "tools/commands.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

const fs::path& tmp_dir() {
  static const fs::path dir = [] {
    std::string tmpl = (fs::temp_directory_path() / "hands_dac_train_XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw Error("mkdtemp failed");
    return fs::path(tmpl);
  }();
  return dir;
}

int run_command(const std::string& name, const std::vector<std::string>& words) {
  for (const Command& c : commands()) {
    if (c.name != name) continue;
    Args a = c.make_args();
    a.parse(words);
    return c.run(a);
  }
  throw Error("no command " + name);
}

// 3 demonstrations at 32 x 32, recorded once for every test here.
const std::string& demos_file() {
  static const std::string path = [] {
    const std::string p = (tmp_dir() / "cube.demos").string();
    if (run_command("demos", {"task=cube-grasp", "episodes=3", "size=32", "out=" + p, "seed=4"}) != 0) {
      throw Error("hands demos failed");
    }
    return p;
  }();
  return path;
}

std::vector<std::string> tiny_dac(const std::string& dir) {
  return {"learner=dac",     "task=cube-grasp",   "agent=h",           "frames=160",
          "seed_frames=60",  "eval_every=80",     "eval_episodes=2",   "envs=2",
          "batch=8",         "size=32",           "hidden=16",         "feature_dim=6",
          "disc_hidden=8",   "checkpoint_every=0", "demos=" + demos_file(), "run_dir=" + dir};
}

int run(std::vector<std::string> words) {
  Args a = train_args();
  a.parse(words);
  return train(a);
}

std::string agent_params(const std::string& dir) {
  return CheckpointFile::read((fs::path(dir) / "checkpoint.bin").string()).get("agent");
}

std::string config_value(const std::string& dir, const std::string& key) {
  const std::string text = read_file((fs::path(dir) / "config.txt").string());
  const size_t at = text.find("\n" + key + "=");
  if (at == std::string::npos) return "";
  const size_t from = at + key.size() + 2;
  return text.substr(from, text.find('\n', from) - from);
}

}  // namespace

// The recorded expert: both cameras, clean actions in [-1, 1], episodes ended by success (the
// cube suite terminates there) within the 40-step limit at action repeat 1.
TEST(Demos, RecordsTheExpert) {
  const learn::Demos d = learn::load_demos(demos_file());
  EXPECT_EQ(d.task, "cube-grasp");
  EXPECT_EQ(d.shift, "train");
  EXPECT_EQ(d.cameras, (std::vector<std::string>{"h", "3"}));
  EXPECT_EQ(d.height, 32);
  EXPECT_EQ(d.action_repeat, 1);
  EXPECT_EQ(d.episodes(), 3);
  // With the noise the expert fails now and then (98 of 100 at seed 0): a failed episode runs to
  // the time limit and is kept, flagged.
  int wins = 0;
  for (int e = 0; e < 3; ++e) {
    wins += d.success[e];
    EXPECT_EQ(d.terminal[e], d.success[e]) << e;
    if (d.terminal[e]) {
      EXPECT_LT(d.lengths[e], 40) << e;
    } else {
      EXPECT_EQ(d.lengths[e], 40) << e;
    }
    EXPECT_GT(d.lengths[e], 5) << e;
  }
  EXPECT_GE(wins, 2);
  for (float a : d.actions) {
    EXPECT_GE(a, -1.f);
    EXPECT_LE(a, 1.f);
  }
  // The same seed records the same file.
  const std::string again = (tmp_dir() / "again.demos").string();
  ASSERT_EQ(run_command("demos", {"task=cube-grasp", "episodes=3", "size=32", "out=" + again, "seed=4"}), 0);
  EXPECT_EQ(read_file(again), read_file(demos_file()));
  // A family with several test distributions is not one distribution.
  EXPECT_THROW(run_command("demos", {"task=cube-grasp", "episodes=1", "split=test", "shift=height",
                                     "out=" + again}),
               ArgError);
}

TEST(TrainDac, ResumesExactlyAndIsThreadIndependent) {
  const std::string straight = (tmp_dir() / "straight").string(), halted = (tmp_dir() / "halted").string();
  const std::string two = (tmp_dir() / "two").string();
  auto a = tiny_dac(straight);
  a.push_back("threads=1");
  ASSERT_EQ(run(a), 0);
  auto words = tiny_dac(halted);
  words.push_back("halt_at=100");
  EXPECT_EQ(run(words), 143);
  ASSERT_EQ(run({"resume=" + halted}), 0);
  for (const char* f : {"eval.csv", "eval_episodes.csv"}) {
    EXPECT_EQ(read_file((fs::path(straight) / f).string()), read_file((fs::path(halted) / f).string())) << f;
  }
  EXPECT_EQ(agent_params(straight), agent_params(halted));
  auto b = tiny_dac(two);
  b.push_back("threads=2");
  ASSERT_EQ(run(b), 0);
  EXPECT_EQ(read_file((fs::path(straight) / "eval.csv").string()), read_file((fs::path(two) / "eval.csv").string()));
  EXPECT_EQ(agent_params(straight), agent_params(two));
  // Action repeat 1: frames are agent steps; evaluations at 0, 80 and 160.
  const auto ev = read_csv_columns((fs::path(straight) / "eval.csv").string());
  EXPECT_EQ(ev.at("frame"), (std::vector<double>{0, 80, 160}));
  EXPECT_EQ(ev.at("step"), ev.at("frame"));
  // DAC's defaults, and the discriminator's loss in train.csv's kl column.
  EXPECT_EQ(config_value(straight, "nstep"), "1");
  EXPECT_EQ(config_value(straight, "lr"), "0.001");
  EXPECT_EQ(config_value(straight, "update_every"), "1");
  EXPECT_EQ(config_value(straight, "replay_capacity"), "0");
  const auto tr = read_csv_columns((fs::path(straight) / "train.csv").string());
  ASSERT_FALSE(tr.at("kl").empty());
  EXPECT_GT(tr.at("kl").back(), 0.0);
}

TEST(TrainDac, Refusals) {
  const std::string dir = (tmp_dir() / "refused").string();
  auto expect_refused = [&](std::vector<std::string> words, const std::string& key, const std::string& needle) {
    try {
      run(words);
      ADD_FAILURE() << key << " was accepted";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), key) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir)) << key;
  };
  auto w = tiny_dac(dir);
  w[14] = "demos=";
  expect_refused(w, "demos", "give demos=FILE");
  w[14] = "demos=" + (tmp_dir() / "nothing.demos").string();
  expect_refused(w, "demos", "no such demonstrations file");
  w = tiny_dac(dir);
  w[9] = "size=40";
  expect_refused(w, "demos", "32x32 images");
  w = tiny_dac(dir);
  w[2] = "agent=h+p";
  expect_refused(w, "agent", "learner=dac");
  w = tiny_dac(dir);
  w.push_back("init_temperature=0.5");
  expect_refused(w, "init_temperature", "learner=drq key");
  w = tiny_dac(dir);
  w.push_back("nstep=3");
  expect_refused(w, "nstep", "1-step");
  std::vector<std::string> v2 = {"task=cube-grasp", "agent=h+p", "gp_weight=1", "run_dir=" + dir};
  expect_refused(v2, "gp_weight", "learner=dac key");
}

}  // namespace hands::tools
