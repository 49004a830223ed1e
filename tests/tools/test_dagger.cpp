// `hands train learner=dagger` end to end at a tiny size (32 px, a ResNet-18 of base width 4):
// the logs a run writes (in the RL trainer's eval.csv format, read by `hands report`), exact
// resume after stops mid-collection and mid-epoch, identical results for 1 and 2 threads, the
// dataset file's checks, and refusals of bad keys.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "learn/kernels/kernels.hpp"
#include "tests/tools/hands_cli.hpp"
#include "tools/dagger.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hands_dagger_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

std::vector<std::string> tiny(const std::string& dir) {
  return {"task=cube-grasp",      "learner=dagger",   "agent=h+p",         "shift=height",
          "rounds=2",             "episodes_per_round=4", "epochs_per_round=2", "eval_every=2",
          "eval_episodes=1",      "envs=3",           "batch=16",          "size=32",
          "base_width=4",         "hidden=8",         "feature_dim=8",     "seed=3",
          "run_dir=" + dir};
}

int run(std::vector<std::string> words) {
  Args a = train_args();
  a.parse(words);
  return train(a);
}

std::string policy(const std::string& dir) {
  return CheckpointFile::read((fs::path(dir) / "checkpoint.bin").string()).get("policy");
}

std::string file(const std::string& dir, const std::string& name) { return read_file((fs::path(dir) / name).string()); }

// train.csv without its wall-clock column.
std::vector<std::vector<double>> train_rows(const std::string& dir) {
  auto cols = read_csv_columns((fs::path(dir) / "train.csv").string());
  std::vector<std::vector<double>> out;
  for (size_t i = 0; i < cols.at("epoch").size(); ++i) {
    out.push_back({cols["epoch"][i], cols["round"][i], cols["loss"][i], cols["nll"][i], cols["entropy"][i],
                   cols["samples"][i]});
  }
  return out;
}

}  // namespace

TEST(Dagger, WritesLogsResumesExactlyAndIgnoresThreads) {
  const std::string straight = fresh_dir("straight"), halted = fresh_dir("halted"), two = fresh_dir("two");
  auto w = tiny(straight);
  w.push_back("threads=1");
  ASSERT_EQ(run(w), 0);
  // eval.csv: the RL trainer's columns, one row per epoch (frame = epoch), rows and episodes.
  const auto ev = read_csv_columns((fs::path(straight) / "eval.csv").string());
  ASSERT_EQ(ev.at("frame"), (std::vector<double>{2, 4}));
  ASSERT_EQ(ev.at("episode"), (std::vector<double>{4, 8}));
  const double rows0 = ev.at("step")[0], rows1 = ev.at("step")[1];
  EXPECT_GT(rows0, 4 * 3);       // the expert needs about 12 steps per episode
  EXPECT_LE(rows0, 4 * 40);
  EXPECT_GT(rows1, rows0);
  // Round 0 is the expert's alone (beta = 1): it always succeeds.
  const auto episodes = read_csv_columns((fs::path(straight) / "eval_episodes.csv").string());
  // Every distribution of the height family (distributions.txt: train, then its tests).
  const std::string dists = file(straight, "distributions.txt");
  const size_t nd = size_t(std::count(dists.begin(), dists.end(), '\n'));
  EXPECT_GE(nd, 5u);
  EXPECT_EQ(episodes.at("frame").size(), 2u * 1 * nd);
  EXPECT_EQ(episodes.at("distribution").back(), double(nd - 1));
  const auto tr = train_rows(straight);
  ASSERT_EQ(tr.size(), 4u);
  EXPECT_EQ(tr[0][5], rows0);
  EXPECT_EQ(tr[3][5], rows1);
  for (const auto& r : tr) EXPECT_TRUE(std::isfinite(r[2]));
  const std::string config = file(straight, "config.txt");
  EXPECT_NE(config.find("frames=4\n"), std::string::npos);
  EXPECT_NE(config.find("eval_every=2\n"), std::string::npos);
  EXPECT_NE(file(straight, "summary.txt").find("frames=4\n"), std::string::npos);
  EXPECT_TRUE(fs::exists(fs::path(straight) / "dataset.bin"));

  // Stopped mid-collection of round 1 (threads 2), then mid-epoch 3 (threads 1), then in the last
  // evaluation, then to the end.
  auto h = tiny(halted);
  h.push_back("threads=2");
  h.push_back("halt_at_rows=" + std::to_string(int64_t(rows0) + 5));
  ASSERT_EQ(run(h), 143);
  const int64_t nb0 = int64_t(rows0) / 16;
  ASSERT_EQ(run({"resume=" + halted, "threads=1", "halt_at=" + std::to_string(2 * nb0 + 1)}), 143);
  EXPECT_EQ(read_csv_columns((fs::path(halted) / "eval.csv").string()).at("frame").size(), 1u);
  // Then halfway through the evaluation after epoch 4: abandoned, redone at the resumption.
  ASSERT_EQ(run({"resume=" + halted, "halt_in_eval=true"}), 143);
  EXPECT_EQ(read_csv_columns((fs::path(halted) / "eval.csv").string()).at("frame").size(), 1u);
  ASSERT_EQ(run({"resume=" + halted}), 0);
  EXPECT_EQ(file(halted, "eval.csv"), file(straight, "eval.csv"));
  EXPECT_EQ(file(halted, "eval_episodes.csv"), file(straight, "eval_episodes.csv"));
  EXPECT_EQ(train_rows(halted), train_rows(straight));
  EXPECT_TRUE(policy(halted) == policy(straight)) << "final parameters differ after resume";

  // Two threads throughout: the same bytes.
  auto t = tiny(two);
  t.push_back("threads=2");
  ASSERT_EQ(run(t), 0);
  EXPECT_EQ(file(two, "eval.csv"), file(straight, "eval.csv"));
  EXPECT_TRUE(policy(two) == policy(straight)) << "1 and 2 threads differ";

  // `hands report` reads the run unchanged.
  const std::string out = fresh_dir("report");
  const auto rep = test::run_hands("report runs=" + straight + " out=" + out);
  EXPECT_EQ(rep.code, 0) << rep.output;
  EXPECT_NE(read_file((fs::path(out) / "report.md").string()).find("h+p"), std::string::npos);
  for (const auto& d : {straight, halted, two, out}) fs::remove_all(d);
}

// precision=bf16 (the ResNet's convolutions and Linear layers in bf16): runs where the CPU has
// bf16 kernels, bit-identical on 1 and 2 threads and different from fp32; refused with one clear
// line, leaving nothing, where the kernel table has none (HANDS_KERNELS=avx512 here, or any table
// on a CPU without AVX512_BF16).
TEST(Dagger, Bf16RunsDeterministicallyOrIsRefused) {
  const std::string d32 = fresh_dir("fp32"), d1 = fresh_dir("bf16_1"), d2 = fresh_dir("bf16_2");
  const std::string refused = fresh_dir("bf16_refused");
  if (hands::kernels::bf16_supported(hands::kernels::table())) {
    auto w = tiny(d1);
    w.push_back("precision=bf16");
    w.push_back("threads=1");
    ASSERT_EQ(run(w), 0);
    auto w2 = tiny(d2);
    w2.push_back("precision=bf16");
    w2.push_back("threads=2");
    ASSERT_EQ(run(w2), 0);
    EXPECT_TRUE(policy(d1) == policy(d2)) << "bf16: 1 and 2 threads differ";
    EXPECT_EQ(file(d1, "eval.csv"), file(d2, "eval.csv"));
    EXPECT_NE(file(d1, "config.txt").find("precision=bf16\n"), std::string::npos);
    ASSERT_EQ(run(tiny(d32)), 0);
    EXPECT_FALSE(policy(d1) == policy(d32)) << "bf16 gave the fp32 parameters";
    const auto r = test::run_hands("train task=cube-grasp learner=dagger agent=h+p precision=bf16 run_dir=" + refused,
                                   "HANDS_KERNELS=avx512");
    EXPECT_NE(r.code, 0) << r.output;
    EXPECT_NE(r.output.find("precision"), std::string::npos) << r.output;
    EXPECT_EQ(test::count_lines(r.output), 1) << r.output;
  } else {
    auto w = tiny(refused);
    w.push_back("precision=bf16");
    try {
      run(w);
      ADD_FAILURE() << "precision=bf16 accepted without bf16 kernels";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), "precision") << e.what();
    }
  }
  EXPECT_FALSE(fs::exists(refused));
  for (const auto& d : {d32, d1, d2}) fs::remove_all(d);
}

TEST(Dagger, RefusesBadKeysLeavingNothing) {
  const std::string dir = fresh_dir("bad");
  struct Case {
    std::string word, key;
  };
  const std::vector<Case> cases = {
      {"seed_frames=100", "seed_frames"},  // an RL key
      {"aug=none", "aug"},                 // a DrQ key
      {"init=/tmp", "init"},               // a DrQ-v2 key
      {"agent=h+3+p", "agent"},            // one camera per policy
      {"task=reach-hard", "task"},
      {"frames=50", "frames"},             // derived: rounds x epochs_per_round
      {"shift=sideways", "shift"},
  };
  for (const auto& c : cases) {
    auto w = tiny(dir);
    for (auto& x : w) {
      if (x.substr(0, x.find('=')) == c.word.substr(0, c.word.find('='))) x = c.word;
    }
    if (std::find(w.begin(), w.end(), c.word) == w.end()) w.push_back(c.word);
    try {
      run(w);
      ADD_FAILURE() << c.word << " was accepted";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), c.key) << c.word << ": " << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << c.word << ": not an ArgError: " << e.what();
    }
    EXPECT_FALSE(fs::exists(dir)) << c.word << " left a run directory";
  }
  // Out of range, at parsing.
  for (const std::string bad : {"rounds=0", "episodes_per_round=-1", "epochs_per_round=0", "base_width=0"}) {
    Args a = train_args();
    EXPECT_THROW(a.parse({bad}), ArgError) << bad;
  }
  // DAgger's keys with another learner.
  {
    Args a = train_args();
    a.parse({"learner=drq", "agent=h+p", "task=cube-grasp", "rounds=3"});
    try {
      check_train_args(a);
      ADD_FAILURE() << "rounds accepted with learner=drq";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), "rounds");
    }
  }
  // The CLI: one line naming the key, exit 2.
  const auto r = test::run_hands("train task=cube-grasp learner=dagger agent=h+p replay_capacity=10 run_dir=" + dir);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("replay_capacity"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir));
}

TEST(Dagger, DatasetFileChecks) {
  const std::string dir = fresh_dir("data");
  fs::create_directories(dir);
  const std::string path = (fs::path(dir) / "dataset.bin").string();
  DaggerDataset::Dims d{10, 8, 8, 6, 4};
  {
    DaggerDataset ds(path, d, false);
    EXPECT_EQ(fs::file_size(path), DaggerDataset::file_bytes(d));
    EXPECT_EQ(ds.committed(), 0);
    for (int r = 0; r < 3; ++r) {
      ds.image(r)[0] = uint8_t(r + 1);
      ds.floats(r)[9] = float(r) + 0.5f;
    }
    ds.commit(3);
    ds.image(3)[0] = 9;  // written, never committed (as a crash before the commit)
  }
  {
    DaggerDataset ds(path, d, true, 3);
    EXPECT_EQ(ds.committed(), 3);
    EXPECT_EQ(ds.image(2)[0], 3);
    EXPECT_EQ(ds.floats(2)[9], 2.5f);
  }
  // A checkpoint that needs more rows than were committed, other sizes, a truncated file.
  EXPECT_THROW(DaggerDataset(path, d, true, 4), Error);
  DaggerDataset::Dims other = d;
  other.height = 16;
  EXPECT_THROW(DaggerDataset(path, other, true, 0), Error);
  fs::resize_file(path, DaggerDataset::file_bytes(d) - 1);
  EXPECT_THROW(DaggerDataset(path, d, true, 0), Error);
  // More than the disk holds: refused up front, naming the need and the free space, no file.
  const std::string big = (fs::path(dir) / "big.bin").string();
  DaggerDataset::Dims huge{int64_t{1} << 36, 84, 84, 6, 4};
  try {
    DaggerDataset ds(big, huge, false);
    ADD_FAILURE() << "a dataset larger than the disk was accepted";
  } catch (const ArgError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("needs"), std::string::npos) << what;
    EXPECT_NE(what.find("free"), std::string::npos) << what;
  }
  EXPECT_FALSE(fs::exists(big));
  fs::remove_all(dir);
}

}  // namespace hands::tools
