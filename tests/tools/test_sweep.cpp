// Sweeps: the expansion order of a sweep file, its refusals (file:line: key), and the local
// backend on tiny runs (DONE markers, skipping finished runs, resuming interrupted ones, SIGTERM
// checkpointing every running run). The Slurm backend has its own test (test_slurm.sh).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"
#include "tests/tools/hands_cli.hpp"
#include "tools/sweep.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

namespace {

fs::path fresh(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hands_sweep_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::string write(const fs::path& path, const std::string& text) {
  write_file_atomic(path.string(), text);
  return path.string();
}

using Result = hands::test::CliResult;

Result hands(const std::string& args) { return hands::test::run_hands(args); }

int count_lines_starting(const fs::path& file, const std::string& prefix) {
  std::ifstream f(file);
  std::string line;
  int n = 0;
  while (std::getline(f, line)) n += line.rfind(prefix, 0) == 0;
  return n;
}

const std::string kTiny = std::string(HANDS_SOURCE_DIR) + "/sweeps/tiny.toml";

// The message of the ArgError load_sweep throws for `text` ("" if it throws none).
std::string refusal(const std::string& text) {
  const fs::path dir = fresh("refuse");
  const std::string file = write(dir / "s.toml", text);
  try {
    load_sweep(file);
  } catch (const ArgError& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind(file + ":", 0), 0u) << what;  // starts with the file's name
    return what.substr(file.size());
  }
  return "";
}

}  // namespace

TEST(Sweep, ExpandsInFileOrderFirstAxisSlowestSeedsFastest) {
  const fs::path dir = fresh("order");
  // task is written before agent, though TOML tables (and toml++) sort keys: agent < task.
  const std::string file = write(dir / "s.toml",
                                 "name = \"order\"\n"
                                 "seeds = [7, 3]\n"
                                 "[train]\n"
                                 "frames = 480\n"
                                 "[grid]\n"
                                 "task = [\"reach-hard\", \"button-press\"]\n"
                                 "agent = [\"p\", \"h+p\", \"3+p\"]\n");
  const Sweep sw = load_sweep(file);
  ASSERT_EQ(sw.runs.size(), 12u);
  EXPECT_EQ(sw.axes, (std::vector<std::string>{"task", "agent"}));
  const char* expect[12][3] = {
      {"reach-hard", "p", "7"},     {"reach-hard", "p", "3"},     {"reach-hard", "h+p", "7"},
      {"reach-hard", "h+p", "3"},   {"reach-hard", "3+p", "7"},   {"reach-hard", "3+p", "3"},
      {"button-press", "p", "7"},   {"button-press", "p", "3"},   {"button-press", "h+p", "7"},
      {"button-press", "h+p", "3"}, {"button-press", "3+p", "7"}, {"button-press", "3+p", "3"},
  };
  for (int i = 0; i < 12; ++i) {
    const SweepRun& r = sw.runs[i];
    EXPECT_EQ(r.index, i);
    EXPECT_EQ(*r.find("task"), expect[i][0]) << i;
    EXPECT_EQ(*r.find("agent"), expect[i][1]) << i;
    EXPECT_EQ(*r.find("seed"), expect[i][2]) << i;
    EXPECT_EQ(*r.find("frames"), "480");
    const Args a = sweep_run_args(r, "somewhere");
    EXPECT_EQ(a.get_string("run_dir"), "somewhere");
    EXPECT_EQ(a.get_int("frames"), 480);
  }
  // sweep.json round trip keeps order and keys.
  const Sweep back = parse_sweep_json(sweep_json(sw), "sweep.json");
  ASSERT_EQ(back.runs.size(), 12u);
  EXPECT_EQ(*back.runs[9].find("agent"), "h+p");
  EXPECT_EQ(*back.runs[9].find("seed"), "3");
  EXPECT_EQ(back.axes, sw.axes);
}

TEST(Sweep, ShippedSweepsLoad) {
  const std::string root = std::string(HANDS_SOURCE_DIR) + "/sweeps/";
  const Sweep t2 = load_sweep(root + "table2.toml");
  EXPECT_EQ(t2.runs.size(), 126u);  // 6 tasks x 7 agents x 3 seeds
  EXPECT_EQ(sweep_run_args(t2.runs[0], "").get_int("frames"), 2000000);
  EXPECT_EQ(*t2.runs[0].find("task"), "handle-press-side");
  EXPECT_EQ(*t2.runs[125].find("task"), "peg-insert-side-hard");
  EXPECT_EQ(*t2.runs[125].find("agent"), "h+3+p+l2");
  EXPECT_EQ(load_sweep(root + "rotation.toml").runs.size(), 24u);
  EXPECT_EQ(load_sweep(root + "reach-hard-small.toml").runs.size(), 4u);
  EXPECT_EQ(load_sweep(root + "tiny.toml").runs.size(), 4u);
  EXPECT_EQ(load_sweep(root + "button-press-small.toml").runs.size(), 10u);  // 2 agents x 5 seeds
  const Sweep dagger = load_sweep(root + "table1-dagger.toml");
  EXPECT_EQ(dagger.runs.size(), 18u);  // 2 agents x 3 shift families x 3 seeds
  EXPECT_EQ(sweep_run_args(dagger.runs[0], "").get_int("frames"), 90);  // epochs: 6 rounds x 15
  EXPECT_EQ(*dagger.runs[17].find("shift"), "textures");
  EXPECT_EQ(load_sweep(root + "table1-dagger-small.toml").runs.size(), 6u);  // 2 agents x 3 families
  EXPECT_EQ(load_sweep(root + "table1-drq.toml").runs.size(), 36u);  // 2 agents x 2 aug x 3 families x 3 seeds
  // The DrQ sweeps take the authors' code's TD target whole: 1-step, time limits terminal.
  for (const char* f : {"table1-drq.toml", "table1-drq-small.toml"}) {
    const Args drq = sweep_run_args(load_sweep(root + f).runs[0], "");
    EXPECT_EQ(drq.get_int("nstep"), 1) << f;
    EXPECT_TRUE(drq.get_bool("timeout_terminal")) << f;
  }
  // DAC (issue 17): 3 demo sets x 2 agents x 5 seeds; distractors: 2 x 2 x 5.
  const Sweep dac = load_sweep(root + "dac.toml");
  EXPECT_EQ(dac.runs.size(), 30u);
  EXPECT_EQ(*dac.runs[0].find("demos"), "demos/cube-train-5.demos");
  EXPECT_EQ(*dac.runs[29].find("agent"), "3");
  EXPECT_EQ(load_sweep(root + "dac-distractors.toml").runs.size(), 20u);
  // Every shipped file, including ones added later, expands into runs `hands train` accepts.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(root)) {
    if (e.path().extension() != ".toml") continue;
    ++files;
    const Sweep sw = load_sweep(e.path().string());
    EXPECT_FALSE(sw.runs.empty()) << e.path();
    for (const auto& run : sw.runs) EXPECT_NO_THROW(sweep_run_args(run, "")) << e.path();
  }
  EXPECT_GE(files, 8);
}

TEST(Sweep, RefusesNamingFileLineAndKey) {
  const std::string head = "name = \"bad\"\nseeds = [1]\n";
  struct Case {
    std::string text, expect;
  };
  const std::vector<Case> cases = {
      {head + "[train]\nframes = 480\ncolour = 3\n", ":5: colour: unknown key"},
      {head + "[grid]\nenvs = [2,\n  0]\n", ":5: envs: value 0 is out of range"},
      {head + "[grid]\nagent = [\"p\", \"x+y\"]\n", ":4: agent: unknown value 'x+y'"},
      {head + "[grid]\nagent = []\n", ":4: agent: empty list"},
      {"name = \"bad\"\nseeds = []\n", ":2: seeds: empty list"},
      {"name = \"bad\"\n", "seeds: missing"},
      {head + "[train]\nframes = 2.5\n", ":4: frames: expected an integer"},
      {head + "[train]\nrun_dir = \"x\"\n", ":4: run_dir: set by the sweep"},
      {head + "[grid]\nseed = [1, 2]\n", ":4: seed: set by the sweep"},
      {head + "[train]\nagent = \"p\"\n[grid]\nagent = [\"p\"]\n", ":6: agent: given twice"},
      {head + "[train]\nagent = [\"p\"]\n", ":4: agent: expected a single value in [train]"},
      {head + "[grid]\nagent = \"p\"\n", ":4: agent: expected a list of values"},
      {head + "[grid]\nagent = [\"p\", \"p\"]\n", ":4: agent: value 'p' is listed twice"},
      {head + "budget = 3\n", ":3: budget: unknown key"},
      {head + "[train]\ninit = \"/nonexistent\"\n", ":4: init: no `hands export` directory"},
      {head + "[train\n", ":3: TOML"},
  };
  for (const auto& c : cases) {
    const std::string got = refusal(c.text);
    EXPECT_NE(got.find(c.expect), std::string::npos) << "expected '" << c.expect << "', got '" << got
                                                     << "' for:\n" << c.text;
  }
}

TEST(Sweep, RefusedSweepWritesNothing) {
  const fs::path dir = fresh("refused_cli");
  const std::string file = write(dir / "s.toml", "name = \"bad\"\nseeds = [1]\n[grid]\nenvs = [0]\n");
  const fs::path out = dir / "out";
  for (const char* backend : {"local", "slurm"}) {
    const Result r = hands("sweep file=" + file + " backend=" + backend + " dir=" + out.string());
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find(file + ":4: envs:"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_FALSE(fs::exists(out));
  }
}

TEST(Sweep, SlurmDryRunPrintsTheArrayScriptAndWritesNothing) {
  const fs::path dir = fresh("dry");
  const Result r = hands("sweep file=" + kTiny + " backend=slurm dry_run=1 jobs=2 dir=" + (dir / "s").string());
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* line : {"#SBATCH --array=0-3%2", "#SBATCH --requeue", "#SBATCH --open-mode=append",
                           "#SBATCH --signal=B:USR1@120", "/logs/%A_%a.out", "#SBATCH --cpus-per-task=1",
                           "#SBATCH --mem=", "#SBATCH --time=10:00", "exec ", " sweep-task dir=",
                           "index=\"$SLURM_ARRAY_TASK_ID\"", "index,dir,task,agent,seed",
                           "3,runs/3,reach-hard,p,2"}) {
    EXPECT_NE(r.output.find(line), std::string::npos) << line << "\n" << r.output;
  }
  EXPECT_FALSE(fs::exists(dir / "s"));
}

TEST(Sweep, LocalRunsWriteDoneSkipFinishedAndResumeInterrupted) {
  const fs::path dir = fresh("local");
  const fs::path a = dir / "a", b = dir / "b";
  // Sweep a: runs 0 and 2 straight through, 2 at once.
  Result r = hands("sweep file=" + kTiny + " jobs=2 threads=2 only=0,2 dir=" + a.string());
  ASSERT_EQ(r.code, 0) << r.output;
  for (int i : {0, 2}) {
    const fs::path rd = a / "runs" / std::to_string(i);
    EXPECT_TRUE(fs::exists(rd / "DONE")) << i;
    EXPECT_TRUE(fs::exists(rd / "eval.csv")) << i;
    EXPECT_EQ(count_lines_starting(rd / "attempts.log", "start "), 1) << i;
  }
  EXPECT_FALSE(fs::exists(a / "runs" / "1"));
  const std::string table = read_file((a / "sweep.json").string());
  EXPECT_NE(table.find("\"agent\": \"p\""), std::string::npos);
  EXPECT_TRUE(fs::exists(a / "runs.csv"));
  EXPECT_TRUE(fs::exists(a / "sweep.toml"));
  // Again: nothing to do, nothing run.
  r = hands("sweep file=" + kTiny + " jobs=2 only=0,2 dir=" + a.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("2 already done, 0 to run"), std::string::npos) << r.output;
  EXPECT_EQ(count_lines_starting(a / "runs" / "0" / "attempts.log", "start "), 1);
  // An array for this directory queues only the runs without DONE.
  r = hands("sweep file=" + kTiny + " backend=slurm dry_run=1 jobs=2 dir=" + a.string());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("#SBATCH --array=1,3%2\n"), std::string::npos) << r.output;

  // Sweep b: run 0 interrupted at frame 400 (as a preemption: checkpoint, exit 143), then the
  // sweep resumes it; its evaluations match sweep a's uninterrupted run 0 exactly.
  r = hands("sweep file=" + kTiny + " jobs=1 only=0 dir=" + b.string());  // creates the dir ...
  ASSERT_EQ(r.code, 0) << r.output;
  fs::remove_all(b / "runs" / "0");  // ... and run 0 again, this time interrupted
  r = hands("sweep-task dir=" + b.string() + " index=0 threads=1 halt_at=400");
  ASSERT_EQ(r.code, 143) << r.output;
  EXPECT_FALSE(fs::exists(b / "runs" / "0" / "DONE"));
  EXPECT_TRUE(fs::exists(b / "runs" / "0" / "checkpoint.bin"));
  const Result st = hands("sweep status dir=" + b.string());
  EXPECT_EQ(st.code, 0) << st.output;
  EXPECT_NE(st.output.find("stopped"), std::string::npos) << st.output;
  r = hands("sweep file=" + kTiny + " jobs=1 only=0 dir=" + b.string());
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path rd = b / "runs" / "0";
  EXPECT_TRUE(fs::exists(rd / "DONE"));
  EXPECT_EQ(count_lines_starting(rd / "attempts.log", "start "), 2);
  EXPECT_NE(read_file((rd / "attempts.log").string()).find("start attempt=2 "), std::string::npos);
  EXPECT_NE(read_file((b / "logs" / "local_0.out").string()).find("resumed "), std::string::npos);
  EXPECT_EQ(read_file((rd / "eval.csv").string()), read_file((a / "runs" / "0" / "eval.csv").string()));
  EXPECT_EQ(read_file((rd / "eval_episodes.csv").string()),
            read_file((a / "runs" / "0" / "eval_episodes.csv").string()));

  // A different sweep file into the same directory is refused before anything runs.
  const std::string other = write(dir / "other.toml", "name = \"other\"\nseeds = [5]\n[train]\nframes = 320\n");
  r = hands("sweep file=" + other + " dir=" + b.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("holds another sweep"), std::string::npos) << r.output;
}

TEST(Sweep, SigtermCheckpointsEveryRunningRunAndStops) {
  const fs::path dir = fresh("sigterm");
  const fs::path s = dir / "s";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = (dir / "sweep.out").string();
    freopen(log.c_str(), "w", stdout);
    freopen(log.c_str(), "a", stderr);
    const std::string file = "file=" + kTiny, d = "dir=" + s.string();
    execl(HANDS_BINARY, HANDS_BINARY, "sweep", file.c_str(), d.c_str(), "jobs=2", "threads=2", nullptr);
    _exit(127);
  }
  // Wait until both first runs are training (their train.csv has rows), then stop the sweep.
  auto rows = [&](int i) {
    std::ifstream f(s / "runs" / std::to_string(i) / "train.csv");
    int n = 0;
    std::string line;
    while (std::getline(f, line)) ++n;
    return n;
  };
  const auto t0 = std::chrono::steady_clock::now();
  while ((rows(0) < 2 || rows(1) < 2) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_GE(rows(0), 2);
  ASSERT_GE(rows(1), 2);
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 143) << read_file((dir / "sweep.out").string());
  for (int i : {0, 1}) {
    const fs::path rd = s / "runs" / std::to_string(i);
    EXPECT_FALSE(fs::exists(rd / "DONE")) << i;
    EXPECT_TRUE(fs::exists(rd / "checkpoint.bin")) << i;
    EXPECT_NE(read_file((rd / "attempts.log").string()).find("code=143"), std::string::npos) << i;
  }
  EXPECT_FALSE(fs::exists(s / "runs" / "2"));  // nothing new started after the signal
  // The same command finishes the sweep: runs 0 and 1 resume, 2 and 3 start.
  const Result r = hands("sweep file=" + kTiny + " jobs=2 threads=2 dir=" + s.string());
  ASSERT_EQ(r.code, 0) << r.output;
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(fs::exists(s / "runs" / std::to_string(i) / "DONE")) << i;
  EXPECT_EQ(count_lines_starting(s / "runs" / "0" / "attempts.log", "start "), 2);
}

TEST(Sweep, OneProcessPerRun) {
  const fs::path dir = fresh("lock");
  const fs::path s = dir / "s";
  ASSERT_EQ(hands("sweep file=" + kTiny + " only=2 dir=" + s.string()).code, 0);  // makes the dir
  fs::remove_all(s / "runs" / "0");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = (dir / "task.out").string();
    freopen(log.c_str(), "w", stdout);
    freopen(log.c_str(), "a", stderr);
    const std::string d = "dir=" + s.string();
    execl(HANDS_BINARY, HANDS_BINARY, "sweep-task", d.c_str(), "index=0", "threads=1", nullptr);
    _exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (!fs::exists(s / "runs" / "0" / "attempts.log") &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  // While run 0 trains, a second process for it is refused and leaves its files alone.
  const Result r = hands("sweep-task dir=" + s.string() + " index=0 lock_wait=0");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("is being run by another process"), std::string::npos) << r.output;
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_file((dir / "task.out").string());
  EXPECT_TRUE(fs::exists(s / "runs" / "0" / "DONE"));
  EXPECT_EQ(count_lines_starting(s / "runs" / "0" / "attempts.log", "start "), 1);
}

TEST(Sweep, ARunKilledWithoutWarningIsMarkedAndRetried) {
  const fs::path dir = fresh("killed");
  const fs::path s = dir / "s";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = (dir / "sweep.out").string();
    freopen(log.c_str(), "w", stdout);
    freopen(log.c_str(), "a", stderr);
    const std::string file = "file=" + kTiny, d = "dir=" + s.string();
    execl(HANDS_BINARY, HANDS_BINARY, "sweep", file.c_str(), d.c_str(), "jobs=1", "only=0,2", nullptr);
    _exit(127);
  }
  // SIGKILL run 0's process (the pid its attempts.log names) as the OOM killer would.
  const fs::path attempts = s / "runs" / "0" / "attempts.log";
  const auto t0 = std::chrono::steady_clock::now();
  std::string text;
  while (text.find(" pid=") == std::string::npos && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    text = fs::exists(attempts) ? read_file(attempts.string()) : "";
  }
  const size_t at = text.find(" pid=");
  ASSERT_NE(at, std::string::npos);
  kill(std::atoi(text.c_str() + at + 5), SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1) << read_file((dir / "sweep.out").string());
  EXPECT_NE(read_file(attempts.string()).find("code=137 by=launcher"), std::string::npos) << read_file(attempts.string());
  EXPECT_TRUE(fs::exists(s / "runs" / "2" / "DONE"));  // the others went on
  const Result st = hands("sweep status dir=" + s.string());
  EXPECT_NE(st.output.find("    0  failed"), std::string::npos) << st.output;
  // The next launch runs it again.
  const Result r = hands("sweep file=" + kTiny + " jobs=1 only=0,2 dir=" + s.string());
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(s / "runs" / "0" / "DONE"));
}

TEST(Train, PhaseEtaUsesTheCurrentPhasesRate) {
  // Seed phase: only its own end, never a whole-run promise from the fast random-action rate.
  EXPECT_EQ(phase_eta(1000, 2000000, 4000, 1000.0), "seed phase ends in 3s, ETA ? (learning rate not measured yet)");
  // Learning: remaining frames over the learning rate.
  EXPECT_EQ(phase_eta(1000000, 2000000, 4000, 6.0), "ETA 46h17m");
  EXPECT_EQ(phase_eta(10, 20, 4000, 0.0), "ETA ?");
}

}  // namespace hands::tools
