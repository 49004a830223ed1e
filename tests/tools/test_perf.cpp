// The performance gate: the Mann-Whitney U test on samples with known p-values, the verdict rule,
// `hands perf compare` on fixed result files (table, exit 0 / 1 / 2), and real `hands perf run`
// A/A and planted-slowdown runs of one tiny headline benchmark, interleaved like the gate.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/files.hpp"
#include "tests/tools/hands_cli.hpp"
#include "tools/perf_stats.hpp"

namespace {

namespace fs = std::filesystem;
using hands::tools::perf::decide;
using hands::tools::perf::mann_whitney;
using hands::tools::perf::min_p;
using hands::tools::perf::Verdict;

// Reference p-values: exact ones by brute-force enumeration of every split of the pooled values
// (all C(m+n, m) of them, written out independently of the recursion under test); normal ones by
// the textbook formula (tie-corrected variance, continuity 0.5) evaluated by hand in Python.
TEST(MannWhitney, ExactSmallSamples) {
  // scipy.stats.mannwhitneyu's documentation example (U = 17, exact p = 0.1111).
  auto r = mann_whitney({19, 22, 16, 29, 24}, {20, 11, 17, 12});
  EXPECT_TRUE(r.exact);
  EXPECT_DOUBLE_EQ(r.u, 17);
  EXPECT_NEAR(r.p, 1.0 / 9.0, 1e-12);
  // Complete separation: p = 2 / C(6, 3) = 0.1 and 2 / C(8, 4) = 1/35.
  r = mann_whitney({1, 2, 3}, {4, 5, 6});
  EXPECT_DOUBLE_EQ(r.u, 0);
  EXPECT_NEAR(r.p, 0.1, 1e-12);
  EXPECT_NEAR(mann_whitney({5, 6, 7, 8}, {1, 2, 3, 4}).p, 2.0 / 70.0, 1e-12);
  // 9 vs 9 interleaved (U = 34): p = 29406 / 48620 by enumeration.
  r = mann_whitney({1.0, 2.5, 3.1, 4.7, 5.2, 6.0, 7.3, 8.8, 9.1}, {2.0, 3.0, 4.0, 5.0, 6.5, 7.0, 8.0, 9.5, 10.5});
  EXPECT_TRUE(r.exact);
  EXPECT_DOUBLE_EQ(r.u, 34);
  EXPECT_NEAR(r.p, 0.604812834224599, 1e-12);
  // Identical distributions in rank terms: p = 1 (clipped).
  EXPECT_DOUBLE_EQ(mann_whitney({1, 4}, {2, 3}).p, 1.0);
}

// The exact recursion against a brute-force enumeration for every size up to 6 x 6.
TEST(MannWhitney, ExactMatchesEnumeration) {
  for (int m = 1; m <= 6; ++m) {
    for (int n = 1; n <= 6; ++n) {
      // x takes every other of the lowest values, a fixed, non-trivial arrangement.
      std::vector<double> x, y;
      for (int i = 0; i < m + n; ++i) ((i % 3 == 1 && static_cast<int>(x.size()) < m) || static_cast<int>(y.size()) == n ? x : y).push_back(i);
      const auto r = mann_whitney(x, y);
      // Brute force: every subset of size m of the ranks 0..m+n-1 as x.
      const int total = m + n;
      double u_obs = 0;
      for (double a : x) {
        for (double b : y) u_obs += a > b;
      }
      const double mu = m * n / 2.0;
      int count = 0, all = 0;
      for (int mask = 0; mask < (1 << total); ++mask) {
        if (__builtin_popcount(static_cast<unsigned>(mask)) != m) continue;
        double u = 0;
        for (int i = 0; i < total; ++i) {
          for (int j = 0; j < total; ++j) u += ((mask >> i) & 1) && !((mask >> j) & 1) && i > j;
        }
        ++all;
        count += std::abs(u - mu) >= std::abs(u_obs - mu) - 1e-9;
      }
      EXPECT_TRUE(r.exact);
      EXPECT_DOUBLE_EQ(r.u, u_obs) << m << "x" << n;
      EXPECT_NEAR(r.p, std::min(1.0, double(count) / all), 1e-12) << m << "x" << n;
    }
  }
}

TEST(MannWhitney, NormalApproximationWithTies) {
  // Ties (2, 3, 4, 5 repeat): U = 14.5, tie-corrected normal p = 0.1276027891814673.
  auto r = mann_whitney({1, 2, 2, 3, 4, 4, 5}, {2, 3, 3, 4, 5, 6, 6, 7});
  EXPECT_FALSE(r.exact);
  EXPECT_DOUBLE_EQ(r.u, 14.5);
  EXPECT_NEAR(r.p, 0.1276027891814673, 1e-12);
  // 25 vs 25 (above the exact limit), y shifted by 10.5: U = 105, p = 5.909644085596031e-05.
  std::vector<double> x, y;
  for (int i = 1; i <= 25; ++i) {
    x.push_back(i);
    y.push_back(i + 10.5);
  }
  r = mann_whitney(x, y);
  EXPECT_FALSE(r.exact);
  EXPECT_DOUBLE_EQ(r.u, 105);
  EXPECT_NEAR(r.p, 5.909644085596031e-05, 1e-15);
  // Everything tied: no evidence.
  EXPECT_DOUBLE_EQ(mann_whitney({3, 3, 3}, {3, 3, 3, 3}).p, 1.0);
}

TEST(MannWhitney, RejectsBadSamples) {
  EXPECT_THROW(mann_whitney({}, {1.0}), std::invalid_argument);
  EXPECT_THROW(mann_whitney({1.0, std::nan("")}, {1.0}), std::invalid_argument);
}

TEST(MannWhitney, SmallestP) {
  EXPECT_NEAR(min_p(3, 3), 0.1, 1e-12);
  EXPECT_NEAR(min_p(4, 4), 2.0 / 70, 1e-12);
  EXPECT_NEAR(min_p(9, 9), 2.0 / 48620, 1e-15);
  EXPECT_DOUBLE_EQ(min_p(1, 1), 1.0);
}

TEST(Verdict, BothSignificanceAndSizeAreNeeded) {
  // Significant and 10 % slower: a regression; 10 % faster: an improvement.
  EXPECT_EQ(decide(0.001, -0.10, 0.05, 0.05), Verdict::regression);
  EXPECT_EQ(decide(0.001, +0.10, 0.05, 0.05), Verdict::improvement);
  // Significant but only 2 % slower: the same (the practical threshold).
  EXPECT_EQ(decide(0.001, -0.02, 0.05, 0.05), Verdict::same);
  // 30 % slower but not significant: the same (noise).
  EXPECT_EQ(decide(0.2, -0.30, 0.05, 0.05), Verdict::same);
  // The boundaries: p == alpha is not significant; a change of exactly -threshold is not beyond it.
  EXPECT_EQ(decide(0.05, -0.5, 0.05, 0.05), Verdict::same);
  EXPECT_EQ(decide(0.01, -0.05, 0.05, 0.05), Verdict::same);
  EXPECT_EQ(decide(0.01, -0.0501, 0.05, 0.05), Verdict::regression);
}

using Proc = hands::test::CliResult;

Proc run(const std::string& args, const std::string& env = "") {
  return hands::test::run_hands(args, env);
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("hands_test_perf_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A perf run file with the given normalised values of one benchmark (raw = 1000 x normalised).
std::string write_results(const fs::path& path, const std::string& name, const std::vector<double>& norm) {
  nlohmann::json b = nlohmann::json::array();
  for (size_t i = 0; i < norm.size(); ++i) {
    b.push_back({{"name", name}, {"run_type", "iteration"}, {"repetition_index", i}, {"rate", 1000 * norm[i]},
                 {"normalised", norm[i]}, {"rate_unit", "x/s"}, {"normalised_unit", "ratio"}});
  }
  hands::write_file_atomic(path.string(), nlohmann::json{{"machine", {{"cpu_model", "test"}}}, {"benchmarks", b}}.dump());
  return path.string();
}

TEST(PerfCompare, VerdictsAndExitCodes) {
  const fs::path d = temp_dir("compare");
  const std::vector<double> base = {1.00, 1.01, 0.99, 1.02, 0.98, 1.00, 1.01, 0.99, 1.00};
  std::vector<double> slow, slight, noisy;
  for (double v : base) {
    slow.push_back(v * 0.85);
    slight.push_back(v * 0.98);
  }
  noisy = {0.70, 1.30, 0.75, 1.25, 0.80, 1.20, 0.85, 1.15, 0.60};  // median 0.85, overlapping
  const std::string a = write_results(d / "a.json", "x", base);
  // A against itself: same, exit 0.
  Proc r = run("perf compare base=" + a + " cand=" + a);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("no regression"), std::string::npos) << r.output;
  // 15 % slower everywhere: significant and beyond 5 %, exit 1 and the row says so.
  r = run("perf compare base=" + a + " cand=" + write_results(d / "slow.json", "x", slow));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("REGRESSION"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("-15.0%"), std::string::npos) << r.output;
  // 2 % slower: significant but under the threshold, exit 0; with threshold=0.01 it is flagged.
  const std::string s = write_results(d / "slight.json", "x", slight);
  EXPECT_EQ(run("perf compare base=" + a + " cand=" + s).code, 0);
  EXPECT_EQ(run("perf compare base=" + a + " cand=" + s + " threshold=0.01").code, 1);
  // Median 15 % slower but the samples overlap too much for the U test: not a regression.
  r = run("perf compare base=" + a + " cand=" + write_results(d / "noisy.json", "x", noisy));
  EXPECT_EQ(r.code, 0) << r.output;
  // Several files per side pool their repetitions (5 + 4 = 9 against 9).
  const std::string s1 = write_results(d / "s1.json", "x", {slow.begin(), slow.begin() + 5});
  const std::string s2 = write_results(d / "s2.json", "x", {slow.begin() + 5, slow.end()});
  r = run("perf compare base=" + a + " cand=" + s1 + "," + s2);
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("9/9"), std::string::npos) << r.output;
}

TEST(PerfCompare, BadInputExitsTwo) {
  const fs::path d = temp_dir("bad");
  const std::string a = write_results(d / "a.json", "x", {1, 1.1, 0.9, 1.05, 0.95});
  Proc r = run("perf compare base=" + a + " cand=" + (d / "missing.json").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("cannot read"), std::string::npos) << r.output;
  hands::write_file_atomic((d / "junk.json").string(), "{not json");
  EXPECT_EQ(run("perf compare base=" + a + " cand=" + (d / "junk.json").string()).code, 2);
  r = run("perf compare base=" + a + " cand=" + write_results(d / "y.json", "y", {1, 1.1, 0.9, 1.05, 0.95}));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("different benchmarks"), std::string::npos) << r.output;
  // 3 repetitions per side can never reach p < 0.05 (smallest p 0.1): refused, not "no regression".
  const std::string three = write_results(d / "three.json", "x", {1, 1.1, 0.9});
  r = run("perf compare base=" + three + " cand=" + three);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("too few repetitions"), std::string::npos) << r.output;
  EXPECT_EQ(run("perf compare base=" + a).code, 2);
  EXPECT_EQ(run("perf compare base=" + a + " cand=" + a + " alpha=2").code, 2);
}

TEST(PerfRun, BadInputExitsTwoAndWritesNothing) {
  const fs::path d = temp_dir("run_bad");
  const std::string out = (d / "o.json").string();
  EXPECT_EQ(run("perf run out=" + out + " filter=nothing-matches").code, 2);
  EXPECT_EQ(run("perf run out=" + out + " filter='('").code, 2);
  Proc r = run("perf run out=" + out + " filter=mj_step", "HANDS_PERF_PLANT=physics/nope:0.1");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("HANDS_PERF_PLANT"), std::string::npos) << r.output;
  EXPECT_EQ(run("perf run out=" + out + " filter=mj_step", "HANDS_PERF_PLANT=physics/mj_step:x").code, 2);
  EXPECT_EQ(run("perf run filter=mj_step").code, 2);  // no out=
  EXPECT_FALSE(fs::exists(out));
  r = run("perf run list=true");
  EXPECT_EQ(r.code, 0);
  for (const char* n : {"physics/mj_step", "physics/batch", "render/atlas", "step/agent", "kernels/encoder/fp32",
                        "update/h+p/fp32", "update/h+3+p+vib3/bf16", "train/frames"}) {
    EXPECT_NE(r.output.find(n), std::string::npos) << n;
  }
}

// The gate's protocol on one tiny benchmark: `reps` processes per side, alternating A B A B.
// Returns the compare run.
Proc interleaved(const std::string& name, int reps, const std::string& cand_env) {
  const fs::path d = temp_dir(name);
  std::string a, b;
  for (int i = 0; i < reps; ++i) {
    std::string fa = (d / "a").string(), fb = (d / "b").string();
    fa += std::to_string(i);
    fb += std::to_string(i);
    fa += ".json";
    fb += ".json";
    EXPECT_EQ(run("perf run filter=^physics/mj_step$ out=" + fa).code, 0);
    EXPECT_EQ(run("perf run filter=^physics/mj_step$ out=" + fb, cand_env).code, 0);
    if (i > 0) {
      a += ',';
      b += ',';
    }
    a += fa;
    b += fb;
  }
  return run("perf compare base=" + a + " cand=" + b);
}

TEST(PerfRun, WritesMachineBlockAndEntries) {
  const fs::path d = temp_dir("run");
  const std::string out = (d / "o.json").string();
  const Proc r = run("perf run reps=2 filter=^physics/mj_step$ rev=test-rev out=" + out);
  ASSERT_EQ(r.code, 0) << r.output;
  const auto doc = nlohmann::json::parse(hands::read_file(out));
  for (const char* k : {"cpu_model", "dispatch_isa", "threads", "LP_NUM_THREADS", "git_revision", "load_avg_start"}) {
    EXPECT_TRUE(doc["machine"].contains(k)) << k;
  }
  EXPECT_EQ(doc["machine"]["git_revision"], "test-rev");
  ASSERT_EQ(doc["benchmarks"].size(), 2u);
  for (const auto& b : doc["benchmarks"]) {
    EXPECT_EQ(b["name"], "physics/mj_step");
    EXPECT_EQ(b["run_type"], "iteration");
    EXPECT_GT(b["rate"].get<double>(), 1000.0);  // mj_steps/s: tens of thousands here
    EXPECT_GT(b["normalised"].get<double>(), 0.0);
    EXPECT_GT(b["real_time"].get<double>(), 0.0);
  }
}

// Same binary against itself: no regression (a false alarm needs p < 0.05 and a > 5 % median
// slowdown of the FMA-normalised rate; measured false-alarm rate in the report of issue 12).
TEST(PerfRun, SameBinaryAgainstItselfIsClean) {
  const Proc r = interleaved("aa", 5, "");
  EXPECT_EQ(r.code, 0) << r.output;
}

// Planted extra work in the candidate is flagged. The plant here doubles the work (2x slower):
// this checks the mechanism with 5 + 5 runs even on a heavily loaded machine; the gate's power
// against 15 % at 9+ repetitions is measured in the report of issue 12, not asserted per build.
TEST(PerfRun, PlantedSlowdownIsFlagged) {
  const Proc r = interleaved("plant", 5, "HANDS_PERF_PLANT=physics/mj_step:1.0");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("REGRESSION"), std::string::npos) << r.output;
}

}  // namespace
