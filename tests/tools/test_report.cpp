// `hands report` on run directories written by hand: the numbers in report.md/report.csv are
// worked out below, so the test checks the protocol, not just that files appear.
#include <gtest/gtest.h>
#include <png.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/files.hpp"
#include "tests/tools/hands_cli.hpp"

namespace {

namespace fs = std::filesystem;

using Result = hands::test::CliResult;

Result run(const std::string& args, const std::string& env = "") {
  return hands::test::run_hands(args, env);
}

bool has(const std::string& text, const std::string& what) { return text.find(what) != std::string::npos; }

// A run directory as `hands train` leaves it: config.txt, eval.csv, and DONE if `done`.
void write_run(const fs::path& dir, const std::string& task, const std::string& agent, int seed,
               const std::vector<double>& test, const std::vector<double>& train, bool done,
               int64_t frames = 4000, int64_t eval_every = 1000) {
  fs::create_directories(dir);
  hands::write_file_atomic((dir / "config.txt").string(),
                           "task=" + task + "\nagent=" + agent + "\nseed=" + std::to_string(seed) +
                               "\nframes=" + std::to_string(frames) + "\nenvs=4\neval_every=" +
                               std::to_string(eval_every) + "\nlr=0.0001\nrun_dir=" + dir.string() + "\n");
  std::string csv = "frame,step,episode,train_success,test_success,train_reward,test_reward\n";
  for (size_t i = 0; i < test.size(); ++i) {
    csv += std::to_string((i + 1) * 1000) + "," + std::to_string((i + 1) * 500) + ",4," + std::to_string(train[i]) + "," +
           std::to_string(test[i]) + ",10,10\n";
  }
  hands::write_file_atomic((dir / "eval.csv").string(), csv);
  if (done) hands::write_file_atomic((dir / "DONE").string(), "");
}

// The CSV's rows as maps from column name to cell (no quoted commas in these files' cells).
std::vector<std::map<std::string, std::string>> read_rows(const std::string& path) {
  const std::string text = hands::read_file(path);
  std::vector<std::vector<std::string>> rows;
  size_t at = 0;
  while (at < text.size()) {
    const size_t nl = text.find('\n', at);
    const std::string line = text.substr(at, nl - at);
    at = nl == std::string::npos ? text.size() : nl + 1;
    std::vector<std::string> cells;
    size_t c = 0;
    while (true) {
      const size_t comma = line.find(',', c);
      std::string cell = line.substr(c, comma - c);
      if (cell.size() >= 2 && cell.front() == '"') cell = cell.substr(1, cell.size() - 2);
      cells.push_back(cell);
      if (comma == std::string::npos) break;
      c = comma + 1;
    }
    rows.push_back(cells);
  }
  std::vector<std::map<std::string, std::string>> out;
  for (size_t r = 1; r < rows.size(); ++r) {
    std::map<std::string, std::string> m;
    for (size_t i = 0; i < rows[0].size() && i < rows[r].size(); ++i) m[rows[0][i]] = rows[r][i];
    out.push_back(m);
  }
  return out;
}

// Width and height of a PNG that libpng decodes completely, or (0, 0).
std::pair<int, int> png_size(const std::string& path) {
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&img, path.c_str())) return {0, 0};
  img.format = PNG_FORMAT_RGB;
  std::vector<uint8_t> px(PNG_IMAGE_SIZE(img));
  const bool ok = png_image_finish_read(&img, nullptr, px.data(), 0, nullptr);
  png_image_free(&img);
  return ok ? std::pair<int, int>{int(img.width), int(img.height)} : std::pair<int, int>{0, 0};
}

// A sweep of 2 agents x 2 tasks x 2 seeds, all finished, plus three runs that must be listed
// and not used: one without DONE, one DONE with too few evaluations, one never started.
fs::path make_sweep(const std::string& name) {
  const fs::path sweep = fs::temp_directory_path() / name;
  fs::remove_all(sweep);
  const fs::path runs = sweep / "runs";
  const std::vector<double> ones = {1, 1, 1, 1};
  int i = 0;
  // h+p: every run's top-3 test values are 0.5, 0.5, 0.5 -> 50 / 50 / 50 [50, 50].
  for (const char* task : {"reach-hard", "button-press"}) {
    for (int seed : {1, 2}) write_run(runs / std::to_string(i++), task, "h+p", seed, {0, 0.5, 0.5, 0.5}, ones, true);
  }
  // 3+p: top-3 test values {0.3 0.2 0.1}, {0.9 0.8 0.7}, {1 1 1}, {0.5 0.5 0.5}. Pooled (12):
  // mean 7.5 / 12 = 62.5 %, median (0.5 + 0.7) / 2 = 60 %, IQM drops int(12/4) = 3 from each
  // end: (0.5 + 0.5 + 0.5 + 0.7 + 0.8 + 0.9) / 6 = 65 %. Train: 3 x 0.6 each -> 60 / 60 / 60.
  const std::vector<double> train6 = {0.6, 0.6, 0.6, 0.0};
  write_run(runs / std::to_string(i++), "reach-hard", "3+p", 1, {0.0, 0.1, 0.2, 0.3}, train6, true);
  write_run(runs / std::to_string(i++), "reach-hard", "3+p", 2, {0.9, 0.8, 0.7, 0.0}, train6, true);
  write_run(runs / std::to_string(i++), "button-press", "3+p", 1, {1, 1, 1, 0}, train6, true);
  write_run(runs / std::to_string(i++), "button-press", "3+p", 2, {0.5, 0.5, 0.5, 0}, train6, true);
  // Not used: a run still going (would pull 3+p's numbers to 0 if it counted), a run marked
  // DONE with 2 of its 4 evaluations, an empty directory.
  write_run(runs / std::to_string(i++), "button-press", "3+p", 3, {0, 0}, {0, 0}, false);
  write_run(runs / std::to_string(i++), "reach-hard", "3+p", 3, {0, 0}, {0, 0}, true);
  fs::create_directories(runs / std::to_string(i++));
  return sweep;
}

}  // namespace

TEST(Report, TableTwoFromASweepDirectory) {
  const fs::path sweep = make_sweep("hands_report_sweep");
  const Result r = run("report dir=" + sweep.string() + " reps=20000");
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path out = sweep / "report";
  const std::string md = hands::read_file((out / "report.md").string());
  // The worked-out rows (test, Table 2's layout) and the settings printed with them.
  EXPECT_TRUE(has(md, "| h+p | 4 | 2 | 50.0 | 50.0 | 50.0 [50.0, 50.0] |")) << md;
  EXPECT_TRUE(has(md, "| 3+p | 4 | 2 | 62.5 | 60.0 | 65.0 [")) << md;
  EXPECT_TRUE(has(md, "| 3+p | 4 | 2 | 60.0 | 60.0 | 60.0 [60.0, 60.0] |")) << md;  // train
  EXPECT_TRUE(has(md, "20000 resamples")) << md;
  EXPECT_TRUE(has(md, "unit=run")) << md;
  EXPECT_TRUE(has(md, "bootstrap seed=0")) << md;
  // Every run that is not used is listed with why.
  EXPECT_TRUE(has(md, "11 runs, 8 done, 1 incomplete, 1 failed, 1 not started; **8 used**")) << md;
  EXPECT_TRUE(has(md, "## Runs not used (3)")) << md;
  EXPECT_TRUE(has(md, (sweep / "runs" / "8").string() + " | button-press | 3+p | 3 | incomplete | no DONE marker")) << md;
  EXPECT_TRUE(has(md, (sweep / "runs" / "9").string() + " | reach-hard | 3+p | 3 | failed | DONE but only 2 of 4 evaluations")) << md;
  EXPECT_TRUE(has(md, (sweep / "runs" / "10").string() + " | - | - | - | not started | no config.txt")) << md;
  // The table is printed too.
  EXPECT_TRUE(has(r.output, "| h+p | 4 | 2 | 50.0 | 50.0 | 50.0 [50.0, 50.0] |")) << r.output;

  const auto rows = read_rows((out / "report.csv").string());
  ASSERT_EQ(rows.size(), 4u);
  std::map<std::string, std::map<std::string, std::string>> by;
  for (const auto& row : rows) by[row.at("agent") + " " + row.at("split")] = row;
  const auto& b = by.at("3+p test");
  EXPECT_DOUBLE_EQ(std::stod(b.at("mean")), 0.625);
  EXPECT_DOUBLE_EQ(std::stod(b.at("median")), 0.6);
  EXPECT_NEAR(std::stod(b.at("iqm")), 0.65, 1e-12);
  EXPECT_EQ(b.at("values"), "12");
  EXPECT_EQ(b.at("reps"), "20000");
  EXPECT_EQ(b.at("unit"), "run");
  const double lo = std::stod(b.at("iqm_ci_lo")), hi = std::stod(b.at("iqm_ci_hi"));
  EXPECT_LT(lo, 0.65);
  EXPECT_GT(hi, 0.65);
  EXPECT_GE(lo, 0.1);
  EXPECT_LE(hi, 1.0);
  EXPECT_EQ(by.at("h+p test").at("iqm_ci_lo"), "0.5");
  EXPECT_EQ(by.at("h+p test").at("iqm_ci_hi"), "0.5");
  const auto runs = read_rows((out / "runs.csv").string());
  ASSERT_EQ(runs.size(), 11u);
  EXPECT_EQ(runs[4].at("top_test"), "0.3;0.2;0.1");
  EXPECT_EQ(runs[8].at("used"), "0");

  // The figures: valid PNGs of the sizes the report asks for.
  EXPECT_EQ(png_size((out / "aggregate_iqm.png").string()), (std::pair<int, int>{1000, 220}));
  EXPECT_EQ(png_size((out / "curves_reach-hard.png").string()), (std::pair<int, int>{1100, 440}));
  EXPECT_EQ(png_size((out / "curves_button-press.png").string()), (std::pair<int, int>{1100, 440}));
  EXPECT_TRUE(has(md, "![IQM with intervals](aggregate_iqm.png)"));
}

TEST(Report, SeedAndUnitKeys) {
  const fs::path sweep = make_sweep("hands_report_keys");
  const std::string d = " dir=" + sweep.string() + " reps=5000";
  ASSERT_EQ(run("report" + d + " out=" + (sweep / "a").string()).code, 0);
  ASSERT_EQ(run("report" + d + " out=" + (sweep / "b").string()).code, 0);
  ASSERT_EQ(run("report" + d + " seed=5 out=" + (sweep / "c").string()).code, 0);
  ASSERT_EQ(run("report" + d + " unit=value out=" + (sweep / "v").string()).code, 0);
  auto csv = [&](const char* o) { return hands::read_file((sweep / o / "report.csv").string()); };
  EXPECT_EQ(csv("a"), csv("b"));  // same seed, same intervals
  EXPECT_NE(csv("a"), csv("c"));  // another seed, other intervals (3+p's are not degenerate)
  const std::string v = hands::read_file((sweep / "v" / "report.md").string());
  EXPECT_TRUE(has(v, "unit=value")) << v;
  // The point estimates do not depend on the bootstrap.
  EXPECT_TRUE(has(v, "| 3+p | 4 | 2 | 62.5 | 60.0 | 65.0 [")) << v;
}

TEST(Report, RunsListAndIncompleteOnRequest) {
  const fs::path sweep = make_sweep("hands_report_runs");
  const fs::path runs = sweep / "runs";
  // Two runs named one by one, one of them unfinished: listed, and used only on request.
  const std::string list = (runs / "0").string() + "," + (runs / "8").string();
  Result r = run("report runs=" + list + " reps=1000 out=" + (sweep / "o").string());
  ASSERT_EQ(r.code, 0) << r.output;
  std::string md = hands::read_file((sweep / "o" / "report.md").string());
  EXPECT_TRUE(has(md, "## Runs not used (1)")) << md;
  EXPECT_FALSE(has(md, "| 3+p | 1 | 1 |")) << md;
  r = run("report runs=" + list + " reps=1000 include_incomplete=1 out=" + (sweep / "o").string());
  ASSERT_EQ(r.code, 0) << r.output;
  md = hands::read_file((sweep / "o" / "report.md").string());
  EXPECT_TRUE(has(md, "| 3+p | 1 | 1 | 0.0 | 0.0 | 0.0 [0.0, 0.0] |")) << md;
  EXPECT_TRUE(has(md, "fewer than top=3")) << md;
}

TEST(Report, BadInputIsOneLineExitTwoAndWritesNothing) {
  const fs::path sweep = make_sweep("hands_report_bad");
  const fs::path out = sweep / "out";
  const std::pair<std::string, std::string> cases[] = {
      {"report", "dir"},
      {"report dir=" + sweep.string() + " runs=" + (sweep / "runs" / "0").string(), "dir"},
      {"report dir=/nonexistent-sweep", "dir"},
      {"report runs=/nonexistent-run", "runs"},
      {"report dir=" + sweep.string() + " unit=task", "unit"},
      {"report dir=" + sweep.string() + " reps=0", "reps"},
  };
  for (const auto& [args, key] : cases) {
    const Result r = run(args + " out=" + out.string());
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(hands::test::count_lines(r.output), 1) << args << ": " << r.output;
    EXPECT_TRUE(has(r.output, key + ":")) << args << ": " << r.output;
  }
  // A corrupt eval.csv in a finished run: named with its line, nothing written.
  hands::write_file_atomic((sweep / "runs" / "5" / "eval.csv").string(),
                           "frame,step,episode,train_success,test_success,train_reward,test_reward\n"
                           "1000,500,4,0.5,abc,1,1\n");
  Result r = run("report dir=" + sweep.string() + " out=" + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_EQ(hands::test::count_lines(r.output), 1) << r.output;
  EXPECT_TRUE(has(r.output, "runs/5/eval.csv: line 2: 'abc' is not a number")) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "nothing may be written on bad input";
  // A success rate outside [0, 1], a config without a task.
  hands::write_file_atomic((sweep / "runs" / "5" / "eval.csv").string(),
                           "frame,step,episode,train_success,test_success,train_reward,test_reward\n"
                           "1000,500,4,0.5,1.5,1,1\n");
  r = run("report dir=" + sweep.string() + " out=" + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(has(r.output, "outside [0, 1]")) << r.output;
  fs::remove_all(sweep / "runs" / "5");
  write_run(sweep / "runs" / "5", "reach-hard", "3+p", 2, {0.9, 0.8, 0.7, 0.0}, {1, 1, 1, 1}, true);
  hands::write_file_atomic((sweep / "runs" / "5" / "config.txt").string(), "agent=3+p\nseed=2\n");
  r = run("report dir=" + sweep.string() + " out=" + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(has(r.output, "config.txt: no 'task' line")) << r.output;
  EXPECT_FALSE(fs::exists(out));
  // Two runs of one agent, task and seed would count twice.
  write_run(sweep / "runs" / "5", "reach-hard", "3+p", 1, {0.9, 0.8, 0.7, 0.0}, {1, 1, 1, 1}, true);
  r = run("report dir=" + sweep.string() + " out=" + out.string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(has(r.output, "are both 3+p | reach-hard | seed 1")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(Report, APlainTrainRunFinishesWithItsSummary) {
  // `hands train` outside a sweep writes no DONE, but summary.txt last: frames >= the config's
  // means finished; fewer (a summary left from a shorter session) does not.
  const fs::path root = fs::temp_directory_path() / "hands_report_summary";
  fs::remove_all(root);
  write_run(root / "a", "reach-hard", "p", 1, {0.2, 0.4, 0.6, 0.8}, {1, 1, 1, 1}, false);
  write_run(root / "b", "reach-hard", "p", 2, {0.2, 0.4, 0.6, 0.8}, {1, 1, 1, 1}, false);
  hands::write_file_atomic((root / "a" / "summary.txt").string(), "frames=4000\nupdates=10\n");
  hands::write_file_atomic((root / "b" / "summary.txt").string(), "frames=2000\nupdates=10\n");
  const Result r = run("report runs=" + (root / "a").string() + "," + (root / "b").string() + " reps=100 out=" +
                       (root / "o").string());
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string md = hands::read_file((root / "o" / "report.md").string());
  EXPECT_TRUE(has(md, "| p | 1 | 1 | 60.0 | 60.0 | 60.0 [60.0, 60.0] |")) << md;
  EXPECT_TRUE(has(md, (root / "b").string() + " | reach-hard | p | 2 | incomplete")) << md;
}

TEST(Report, AgentsAreSplitByAnyOtherKeyTheRunsVary) {
  // Two learning rates of one agent in one sweep are two rows, never pooled.
  const fs::path sweep = fs::temp_directory_path() / "hands_report_lr";
  fs::remove_all(sweep);
  write_run(sweep / "runs" / "0", "reach-hard", "p", 1, {1, 1, 1, 1}, {1, 1, 1, 1}, true);
  write_run(sweep / "runs" / "1", "reach-hard", "p", 1, {0, 0, 0, 0}, {0, 0, 0, 0}, true);
  hands::write_file_atomic((sweep / "runs" / "1" / "config.txt").string(),
                           "task=reach-hard\nagent=p\nseed=1\nframes=4000\nenvs=4\neval_every=1000\nlr=0.001\n");
  const Result r = run("report dir=" + sweep.string() + " reps=100");
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string md = hands::read_file((sweep / "report" / "report.md").string());
  EXPECT_TRUE(has(md, "| p lr=0.0001 | 1 | 1 | 100.0 |")) << md;
  EXPECT_TRUE(has(md, "| p lr=0.001 | 1 | 1 | 0.0 |")) << md;
}

TEST(Report, MissingPlotDriverIsAClearErrorNotACrash) {
  // PLplot looks for its dynamic drivers in PLPLOT_DRV_DIR: an empty one hides the cairo driver.
  const fs::path sweep = make_sweep("hands_report_nodriver");
  fs::create_directories(sweep / "empty-drivers");
  const Result r = run("report dir=" + sweep.string() + " reps=100", "PLPLOT_DRV_DIR=" + (sweep / "empty-drivers").string());
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_EQ(hands::test::count_lines(r.output), 1) << r.output;
  EXPECT_TRUE(has(r.output, "plplot-driver-cairo")) << r.output;
  EXPECT_FALSE(fs::exists(sweep / "report" / "report.md"));
}

namespace {

// A cube-grasp run of a shift family: distributions.txt (train + one line per test distribution:
// `names`, or test0, test1, ...), eval_episodes.csv with `episodes` episodes per distribution per
// evaluation (successes per distribution = episodes * rate), and eval.csv's test_success the mean
// over the tests, as `hands train` writes them.
void write_cube_run(const fs::path& dir, const std::string& agent, int seed, const std::string& shift,
                    const std::vector<std::vector<double>>& dist_rates, int episodes = 2,
                    const std::vector<std::string>& names = {}) {
  const size_t nd = dist_rates.size(), ne = dist_rates[0].size();
  std::vector<double> test(ne, 0), train(ne, 1);
  for (size_t i = 0; i < ne; ++i) {
    for (size_t k = 0; k < nd; ++k) test[i] += dist_rates[k][i] / double(nd);
  }
  write_run(dir, "cube-grasp", agent, seed, test, train, true);
  hands::write_file_atomic((dir / "config.txt").string(), hands::read_file((dir / "config.txt").string()) + "shift=" + shift + "\n");
  std::string lines = "train\n";
  for (size_t k = 0; k < nd; ++k) lines += (names.empty() ? "test" + std::to_string(k) : names[k]) + "\n";
  hands::write_file_atomic((dir / "distributions.txt").string(), lines);
  std::string ep = "frame,split,layout,success,reward,first_success_step,distribution\n";
  for (size_t i = 0; i < ne; ++i) {
    const std::string f = std::to_string((i + 1) * 1000);
    for (int l = 0; l < episodes; ++l) ep += f + ",0," + std::to_string(l) + ",1,5,3,0\n";
    for (size_t k = 0; k < nd; ++k) {
      const int wins = int(dist_rates[k][i] * episodes + 0.5);
      for (int l = 0; l < episodes; ++l) {
        ep += f + ",1," + std::to_string(l) + "," + (l < wins ? "1" : "0") + ",5,-1," + std::to_string(k + 1) + "\n";
      }
    }
  }
  hands::write_file_atomic((dir / "eval_episodes.csv").string(), ep);
}

std::map<std::string, std::string> test_row(const fs::path& sweep) {
  const auto rows = read_rows((sweep / "report" / "report.csv").string());
  for (const auto& r : rows) {
    if (r.at("split") == "test") return r;
  }
  return {};
}

}  // namespace

// pool=each: with several test distributions a run contributes the top-3 of each one (not of
// their mean), pooled; the shift family is its own stratum, not another agent; a test
// distribution that is the family's training set (named as the train one, as older runs wrote
// distractors-mix, or marked in-distribution) is shown but never pooled.
TEST(Report, CubeRunsPoolTheTopThreeOfEveryTestDistribution) {
  const fs::path sweep = fs::temp_directory_path() / "hands_report_cube";
  fs::remove_all(sweep);
  // Per distribution top-3: {1 1 .5}, {1 0 0}, {.5 .5 .5}, {0 0 0}: 12 values summing to 5 ->
  // mean 5/12; the top-3 of the mean curve (.375 .25 .375 .375) would give 37.5 % instead. The
  // fifth test distribution is the train set again (always 1): not pooled.
  const std::vector<std::vector<double>> rates = {{0, 0.5, 1, 1}, {1, 0, 0, 0}, {0.5, 0.5, 0.5, 0.5}, {0, 0, 0, 0}, {1, 1, 1, 1}};
  write_cube_run(sweep / "runs" / "0", "h+p", 1, "height", rates, 2, {"test0", "test1", "test2", "test3", "train"});
  // A second family of the same agent: one test distribution always 1 -> top-3 {1 1 1}, and its
  // training set marked in-distribution (always 0): not pooled.
  write_cube_run(sweep / "runs" / "1", "h+p", 1, "distractors", {{1, 1, 1, 1}, {0, 0, 0, 0}}, 2,
                 {"test0", "mix in-distribution (evaluated, not in test_success)"});
  const Result r = run("report dir=" + sweep.string() + " reps=2000 pool=each");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto rows = read_rows((sweep / "report" / "report.csv").string());
  ASSERT_EQ(rows.size(), 2u);  // one agent (h+p), train and test: the shift does not split it
  const auto t = test_row(sweep);
  EXPECT_EQ(t.at("agent"), "h+p");
  EXPECT_EQ(t.at("values"), "15");
  EXPECT_EQ(t.at("tasks"), "2");
  EXPECT_NEAR(std::stod(t.at("mean")), 8.0 / 15.0, 1e-9);  // report.csv has 10 digits
  const auto runs = read_rows((sweep / "report" / "runs.csv").string());
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].at("top_test"), "1;1;0.5;1;0;0;0.5;0.5;0.5;0;0;0");
  EXPECT_EQ(runs[0].at("task"), "cube-grasp:height");
  const std::string md = hands::read_file((sweep / "report" / "report.md").string());
  EXPECT_TRUE(has(md, "## Test success per distribution")) << md;
  EXPECT_TRUE(has(md, "| h+p | 83.3 (1) | 33.3 (1) | 50.0 (1) | 0.0 (1) | 100.0 (1) | 100.0 (1) | 0.0 (1) |")) << md;
  EXPECT_TRUE(has(md, "cube-grasp:height train (train set, not pooled)")) << md;
  EXPECT_TRUE(has(md, "cube-grasp:distractors mix (train set, not pooled)")) << md;
  EXPECT_TRUE(fs::exists(sweep / "report" / "distributions_cube-grasp_height.png"));

  // pool=mean (the default, Table 1's): one value per evaluation, the mean over the
  // out-of-distribution tests (.375 .25 .375 .375), and per run the mean of its top 3: .375;
  // the second run gives 1. Pooled {.375, 1}: mean = median = .6875 (pool=each: 8/15).
  const Result m = run("report dir=" + sweep.string() + " reps=2000");
  ASSERT_EQ(m.code, 0) << m.output;
  const auto tm = test_row(sweep);
  EXPECT_EQ(tm.at("values"), "2");
  EXPECT_NEAR(std::stod(tm.at("mean")), 0.6875, 1e-9);
  EXPECT_NEAR(std::stod(tm.at("median")), 0.6875, 1e-9);
  const auto runs_m = read_rows((sweep / "report" / "runs.csv").string());
  EXPECT_EQ(runs_m[0].at("top_test"), "0.375");
  EXPECT_EQ(runs_m[1].at("top_test"), "1");
  EXPECT_EQ(runs_m[0].at("top_train"), "1");

  // An evaluation of eval.csv that eval_episodes.csv lacks is a bad file, named.
  const fs::path ep = sweep / "runs" / "0" / "eval_episodes.csv";
  std::string text = hands::read_file(ep.string());
  text = text.substr(0, text.find("\n4000,"));
  hands::write_file_atomic(ep.string(), text + "\n");
  const Result bad = run("report dir=" + sweep.string());
  EXPECT_EQ(bad.code, 2) << bad.output;
  EXPECT_TRUE(has(bad.output, "eval_episodes.csv")) << bad.output;
  EXPECT_TRUE(has(bad.output, "at frame 4000")) << bad.output;
  fs::remove_all(sweep);
}

// The paper's DAgger median 61.1 % (Table 1) is 220/360: a distractor run's three best
// evaluations with 80, 70 and 70 successes of 6 distributions x 20 episodes. pool=mean gives
// exactly that value per run (the in-distribution distractors-mix, always 1, is not counted), and
// it is the median of the agent's three families; no top-3 of single distributions can give it
// (their values are multiples of 5 %, medians of 2.5 %).
TEST(Report, TableOnesMedianIsTheMeanOfARunsTopThreeFamilyMeans) {
  const fs::path sweep = fs::temp_directory_path() / "hands_report_table1";
  fs::remove_all(sweep);
  // Evaluations (columns) with 80, 70, 70 and 50 of 120 successes.
  const std::vector<std::vector<double>> distractors = {
      {1, 1, 1, 0.5}, {1, 1, 0.5, 0.5}, {1, 0.5, 1, 0.5}, {0.5, 0.5, 0.5, 0.5}, {0.5, 0.5, 0.5, 0.5}, {0, 0, 0, 0},
      {1, 1, 1, 1}};
  write_cube_run(sweep / "runs" / "0", "3+p", 1, "distractors", distractors, 20,
                 {"red", "green", "blue", "brown", "white", "black", "distractors-mix in-distribution (evaluated)"});
  write_cube_run(sweep / "runs" / "1", "3+p", 1, "height", {{1, 1, 1, 1}, {1, 1, 1, 1}, {1, 1, 1, 1}, {1, 1, 1, 1}}, 20);
  write_cube_run(sweep / "runs" / "2", "3+p", 1, "textures", {{0.2, 0.2, 0.2, 0.2}}, 20);
  const Result r = run("report dir=" + sweep.string() + " reps=2000");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto t = test_row(sweep);
  EXPECT_EQ(t.at("values"), "3");
  EXPECT_NEAR(std::stod(t.at("median")), 220.0 / 360.0, 1e-9);
  EXPECT_NEAR(std::stod(t.at("mean")), (220.0 / 360.0 + 1 + 0.2) / 3, 1e-9);
  EXPECT_TRUE(has(hands::read_file((sweep / "report" / "report.md").string()), "| 3+p | 3 | 3 | 60.4 | 61.1 |"));
  // pool=each on the same runs: 18 + 12 + 3 values, median a multiple of 2.5 %.
  const Result e = run("report dir=" + sweep.string() + " reps=2000 pool=each");
  ASSERT_EQ(e.code, 0) << e.output;
  const auto te = test_row(sweep);
  EXPECT_EQ(te.at("values"), "33");
  EXPECT_NEAR(std::stod(te.at("median")), 1.0, 1e-9);
  fs::remove_all(sweep);
}
