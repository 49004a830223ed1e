// kill -9 at an arbitrary instant, then resume (issue 24): a run killed after its replay ring has
// wrapped and after a checkpoint, between two checkpoints, resumes to exactly the files of a run
// never interrupted — eval.csv, eval_episodes.csv, train.csv (but its timing columns), the final
// parameters and the replay file byte for byte — for every learner with a replay (DrQ-v2, DrQ,
// DAC) and through `hands sweep` (the sweep and its runs killed together, the command re-run).
// Real processes of the hands binary and a real SIGKILL, nothing simulated.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/files.hpp"

namespace {

namespace fs = std::filesystem;

// Per test process: the runs of an earlier test process that timed out (their sessions are their
// own, so a test harness's kill does not reach them) never write into this one's directories.
fs::path fresh(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hands_kill_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Starts `hands args...` in a session of its own (so a sweep and the runs it forks can be killed
// together), stdout and stderr to `log`.
pid_t start(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setsid();
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // dies with the test (a timeout's kill, a crash)
    std::FILE* out = std::freopen(log.c_str(), "w", stdout);
    std::FILE* err = std::freopen(log.c_str(), "a", stderr);
    if (!out || !err) ::_exit(126);
    std::vector<char*> argv;
    std::string exe = HANDS_BINARY;
    argv.push_back(exe.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(HANDS_BINARY, argv.data());
    ::_exit(127);
  }
  return pid;
}

int finish(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

int run(const std::vector<std::string>& args, const fs::path& log) { return finish(start(args, log)); }

// The frame of train.csv's newest row (-1 before the first).
int64_t last_frame(const fs::path& train_csv) {
  std::ifstream f(train_csv);
  std::string line, last;
  while (std::getline(f, line)) {
    if (!line.empty() && line.back() == '\n') line.pop_back();
    if (!line.empty()) last = line;
  }
  if (last.empty() || last.rfind("frame", 0) == 0) return -1;
  return std::atoll(last.c_str());
}

// Polls `ready` every 2 ms (a few agent steps at these sizes) for up to eight minutes (the
// debug preset's -O0 + sanitizers runs ~30x slower than release).
bool wait_for(const std::function<bool()>& ready) {
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::minutes(8)) {
    if (ready()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

std::string file(const fs::path& p) { return fs::exists(p) ? hands::read_file(p.string()) : "<missing " + p.string() + ">"; }

std::string agent_params(const fs::path& run) {
  return hands::CheckpointFile::read((run / "checkpoint.bin").string()).get("agent");
}

using Columns = std::map<std::string, std::vector<double>>;

// The first column and row where two CSVs differ, for a failure message of one line.
std::string first_difference(const Columns& a, const Columns& b) {
  for (const auto& [name, va] : a) {
    const auto it = b.find(name);
    if (it == b.end()) return "column " + name + " missing";
    const std::vector<double>& vb = it->second;
    for (size_t i = 0; i < std::min(va.size(), vb.size()); ++i) {
      if (va[i] != vb[i]) {
        return name + " row " + std::to_string(i) + ": " + std::to_string(va[i]) + " vs " + std::to_string(vb[i]);
      }
    }
    if (va.size() != vb.size()) return name + ": " + std::to_string(va.size()) + " vs " + std::to_string(vb.size()) + " rows";
  }
  return "columns differ";
}

// Every file a resumed run must reproduce, compared with the uninterrupted run's.
void expect_same_run(const fs::path& straight, const fs::path& resumed) {
  for (const char* f : {"eval.csv", "eval_episodes.csv"}) EXPECT_EQ(file(straight / f), file(resumed / f)) << f;
  auto tr = hands::read_csv_columns((straight / "train.csv").string());
  auto tk = hands::read_csv_columns((resumed / "train.csv").string());
  for (const char* timing : {"fps", "updates_per_s", "wall_s"}) tr.erase(timing), tk.erase(timing);
  EXPECT_TRUE(tr == tk) << "train.csv (without its timing columns) differs: " << first_difference(tr, tk);
  EXPECT_GE(tr.at("frame").size(), 10u);
  EXPECT_TRUE(file(straight / "replay.bin") == file(resumed / "replay.bin")) << "replay.bin differs";
  EXPECT_TRUE(agent_params(straight) == agent_params(resumed)) << "final parameters differ";
}

// The run's settings: the replay holds 100 steps per env (2 envs), checkpoints every 200 frames;
// at 2 agent steps of 2 frames per iteration the rings wrap after ~4 * 100 frames.
struct KillCase {
  std::vector<std::string> args;  // without run_dir
  int64_t wrapped_at;             // frames after which every ring has wrapped
  int64_t checkpoint_every;
};

// Kills a run of `c` after its ring has wrapped and after a checkpoint that followed the wrap,
// in the middle of a checkpoint interval (so the steps written after that checkpoint would reach
// its window without slack), resumes it, and compares with a run never interrupted.
void kill_and_resume(const std::string& name, const KillCase& c) {
  const fs::path root = fresh(name);
  const fs::path straight = root / "straight", killed = root / "killed";
  std::vector<std::string> a = c.args;
  a.push_back("run_dir=" + straight.string());
  ASSERT_EQ(run(a, root / "straight.log"), 0) << file(root / "straight.log");

  a.back() = "run_dir=" + killed.string();
  const pid_t pid = start(a, root / "killed.log");
  int64_t at = -1;
  const bool hit = wait_for([&] {
    at = last_frame(killed / "train.csv");
    const int64_t into = at % c.checkpoint_every;
    return at > c.wrapped_at + c.checkpoint_every && into >= c.checkpoint_every * 2 / 5 &&
           into <= c.checkpoint_every * 4 / 5 && fs::exists(killed / "checkpoint.bin");
  });
  ::kill(pid, SIGKILL);
  EXPECT_EQ(finish(pid), 128 + SIGKILL);
  ASSERT_TRUE(hit) << "the run never reached the kill point; last frame " << at << "\n" << file(root / "killed.log");
  ASSERT_FALSE(fs::exists(killed / "summary.txt")) << "the run finished before the kill";

  ASSERT_EQ(run({"train", "resume=" + killed.string()}, root / "resume.log"), 0) << file(root / "resume.log");
  // It resumed from a checkpoint taken after the ring wrapped.
  const std::string log = file(root / "resume.log");
  const size_t p = log.find("resumed ");
  ASSERT_NE(p, std::string::npos) << log;
  const int64_t from = std::atoll(log.c_str() + log.find(" at ", p) + 4);
  EXPECT_GT(from, c.wrapped_at) << log;  // (on a loaded machine the run may pass a checkpoint
                                          // between the poll and the kill: no upper check)
  expect_same_run(straight, killed);
  if (!::testing::Test::HasFailure()) fs::remove_all(root);
}

std::vector<std::string> tiny_rl() {
  return {"train",          "task=reach-hard",   "seed=1",          "frames=1600",     "envs=2",
          "batch=8",        "size=32",           "seed_frames=160", "eval_every=400",  "eval_episodes=2",
          "episode_steps=20", "hidden=16",       "feature_dim=6",   "threads=1",       "replay_capacity=200",
          "checkpoint_every=200"};
}

// 3 cube demonstrations at 32 x 32 for DAC.
fs::path demos() {
  static const fs::path path = [] {
    const fs::path dir = fresh("demos");
    const fs::path p = dir / "cube.demos";
    const int code = run({"demos", "task=cube-grasp", "episodes=3", "size=32", "seed=4", "out=" + p.string()},
                         dir / "demos.log");
    if (code != 0) throw std::runtime_error("hands demos failed: " + file(dir / "demos.log"));
    return p;
  }();
  return path;
}

}  // namespace

TEST(KillResume, DrqV2AfterTheRingWrapped) {
  std::vector<std::string> a = tiny_rl();
  a.push_back("agent=h+3+p+vib3");
  a.push_back("update_every=2");
  kill_and_resume("drqv2", {a, 400, 200});
}

TEST(KillResume, DrqAfterTheRingWrapped) {
  std::vector<std::string> a = tiny_rl();
  a.push_back("learner=drq");
  a.push_back("agent=h+p");
  a.push_back("update_every=2");
  kill_and_resume("drq", {a, 400, 200});
}

TEST(KillResume, DacAfterTheRingWrapped) {
  // Action repeat 1: 2 frames per iteration, the 100-step rings wrap after ~200 frames.
  const std::vector<std::string> a = {
      "train",          "learner=dac",      "task=cube-grasp",  "agent=h",          "seed=1",
      "frames=900",     "envs=2",           "batch=8",          "size=32",          "seed_frames=60",
      "eval_every=300", "eval_episodes=2",  "episode_steps=20", "hidden=16",        "feature_dim=6",
      "disc_hidden=8",  "threads=1",        "replay_capacity=200", "checkpoint_every=100",
      "demos=" + demos().string()};
  kill_and_resume("dac", {a, 210, 100});
}

// The same through a sweep: the launcher and both its runs killed with SIGKILL mid-run, the same
// command run again; every run equals the one of a sweep never interrupted.
TEST(KillResume, SweepKilledAndRunAgain) {
  const fs::path root = fresh("sweep");
  std::string toml = "name = \"kill\"\nseeds = [1, 2]\n[train]\n";
  for (const std::string& kv : tiny_rl()) {
    const size_t eq = kv.find('=');
    if (eq == std::string::npos || kv.rfind("seed=", 0) == 0 || kv.rfind("threads=", 0) == 0) continue;
    const std::string key = kv.substr(0, eq), value = kv.substr(eq + 1);
    const bool number = value.find_first_not_of("0123456789") == std::string::npos;
    toml += key + " = " + (number ? value : "\"" + value + "\"") + "\n";
  }
  toml += "agent = \"h+3+p+vib3\"\nupdate_every = 2\n";
  const fs::path sweep_file = root / "kill.toml";
  hands::write_file_atomic(sweep_file.string(), toml);
  const std::vector<std::string> base = {"sweep", "file=" + sweep_file.string(), "jobs=2", "threads=2"};

  auto with_dir = [&](const fs::path& d) {
    std::vector<std::string> a = base;
    a.push_back("dir=" + d.string());
    return a;
  };
  ASSERT_EQ(run(with_dir(root / "straight"), root / "straight.log"), 0) << file(root / "straight.log");

  const fs::path killed = root / "killed";
  const pid_t pid = start(with_dir(killed), root / "killed.log");
  auto frame = [&](int i) { return last_frame(killed / "runs" / std::to_string(i) / "train.csv"); };
  const bool hit = wait_for([&] {
    const int64_t f0 = frame(0), f1 = frame(1);
    const bool wrapped = f0 > 400 + 200 && f1 > 400 + 200;
    const bool mid = (f0 % 200 >= 80 && f0 % 200 <= 160) || (f1 % 200 >= 80 && f1 % 200 <= 160);
    return wrapped && mid;
  });
  ::kill(-pid, SIGKILL);  // the launcher and every run it started
  finish(pid);
  // The runs (reparented to init when the launcher died) are gone once the group is empty.
  EXPECT_TRUE(wait_for([&] { return ::kill(-pid, 0) != 0; })) << "processes of the killed sweep remain";
  ASSERT_TRUE(hit) << "frames " << frame(0) << ", " << frame(1) << "\n" << file(root / "killed.log");
  for (int i : {0, 1}) ASSERT_FALSE(fs::exists(killed / "runs" / std::to_string(i) / "DONE")) << i;
  // The status shows the killed runs as interrupted, not running.
  ASSERT_EQ(run({"sweep", "status", "dir=" + killed.string()}, root / "status.log"), 0);
  EXPECT_NE(file(root / "status.log").find("interrupted"), std::string::npos) << file(root / "status.log");

  ASSERT_EQ(run(with_dir(killed), root / "again.log"), 0) << file(root / "again.log");
  for (int i : {0, 1}) {
    SCOPED_TRACE("run " + std::to_string(i));
    expect_same_run(root / "straight" / "runs" / std::to_string(i), killed / "runs" / std::to_string(i));
  }
  if (!::testing::Test::HasFailure()) fs::remove_all(root);
}

// DAgger has no ring: its dataset only grows, and a checkpoint counts the rows it holds; rows
// collected after the checkpoint are collected again, identically, by the resumed run. Killed in
// round 2 (after round 1's checkpoints), resumed, compared with a run never interrupted.
TEST(KillResume, DaggerMidRound) {
  const fs::path root = fresh("dagger");
  const std::vector<std::string> base = {
      "train",         "task=cube-grasp", "learner=dagger",       "agent=h+p",          "shift=height",
      "rounds=3",      "episodes_per_round=4", "epochs_per_round=2", "eval_every=2", "eval_episodes=1",
      "envs=3",        "batch=16",        "size=32",              "base_width=4",       "hidden=8",
      "feature_dim=8", "seed=3",          "threads=1"};
  auto with_dir = [&](const fs::path& d) {
    std::vector<std::string> a = base;
    a.push_back("run_dir=" + d.string());
    return a;
  };
  const fs::path straight = root / "straight", killed = root / "killed";
  ASSERT_EQ(run(with_dir(straight), root / "straight.log"), 0) << file(root / "straight.log");
  const pid_t pid = start(with_dir(killed), root / "killed.log");
  auto epochs = [&] {
    std::ifstream f(killed / "train.csv");
    std::string line;
    int n = -1;
    while (std::getline(f, line)) n += !line.empty();
    return n;
  };
  const bool hit = wait_for([&] { return epochs() >= 2; });  // round 1 trained: round 2 collects
  ::kill(pid, SIGKILL);
  finish(pid);
  ASSERT_TRUE(hit) << file(root / "killed.log");
  ASSERT_FALSE(fs::exists(killed / "summary.txt")) << "the run finished before the kill";
  ASSERT_EQ(run({"train", "resume=" + killed.string()}, root / "resume.log"), 0) << file(root / "resume.log");
  for (const char* f : {"eval.csv", "eval_episodes.csv", "dataset.bin"}) {
    EXPECT_TRUE(file(straight / f) == file(killed / f)) << f << " differs";
  }
  auto ts = hands::read_csv_columns((straight / "train.csv").string());
  auto tk = hands::read_csv_columns((killed / "train.csv").string());
  ts.erase("time"), tk.erase("time");
  EXPECT_TRUE(ts == tk) << "train.csv differs: " << first_difference(ts, tk);
  EXPECT_TRUE(hands::CheckpointFile::read((straight / "checkpoint.bin").string()).get("policy") ==
              hands::CheckpointFile::read((killed / "checkpoint.bin").string()).get("policy"));
  if (!::testing::Test::HasFailure()) fs::remove_all(root);
}
