// Every bench program's standard output is one valid JSON document under
// --benchmark_format=json (anything a program prints besides the report, such as bench_render's
// summary table or `hands train`'s progress lines in bench_update, must go to stderr), and the
// report holds the benchmarks the filter selected, run without error.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

namespace {

struct Output {
  std::string out;
  int status = -1;
};

Output run(const std::string& command) {
  Output r;
  FILE* p = ::popen(command.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  r.status = ::pclose(p);
  return r;
}

// Runs `program` with `filter` (and `env` in front of it), parses standard output as JSON and
// checks that at least one benchmark matching `expect` ran without error.
void check(const std::string& program, const std::string& filter, const std::string& expect,
           const std::string& env = "") {
  const Output r = run(env + " '" + program + "' --benchmark_format=json --benchmark_filter='" + filter +
                       "' 2>/dev/null");
  ASSERT_EQ(r.status, 0) << program;
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(r.out);
  } catch (const std::exception& e) {
    FAIL() << program << ": standard output is not one JSON document: " << e.what() << "\n--- output ---\n"
           << r.out;
  }
  ASSERT_TRUE(doc.contains("context")) << program;
  ASSERT_TRUE(doc.contains("benchmarks") && doc["benchmarks"].is_array()) << program;
  int found = 0;
  for (const auto& b : doc["benchmarks"]) {
    EXPECT_FALSE(b.value("error_occurred", false)) << program << " " << b.value("name", "") << ": "
                                                   << b.value("error_message", "");
    if (b.value("name", "").find(expect) != std::string::npos) ++found;
  }
  EXPECT_GT(found, 0) << program << ": no benchmark named like " << expect;
}

// Names carry Google Benchmark suffixes ("baseline/lp:0/iterations:6/manual_time").
TEST(BenchJson, Render) { check(BENCH_RENDER, "^baseline/lp:0/", "baseline/lp:0"); }
TEST(BenchJson, Physics) { check(BENCH_PHYSICS, "BM_RawMjStep", "BM_RawMjStep"); }
TEST(BenchJson, Step) {
  check(BENCH_STEP, "BM_AgentStep/envs:32/threads:2/contexts:1", "BM_AgentStep");
}
TEST(BenchJson, Kernels) {
  check(BENCH_KERNELS, "BM_FmaPeak|BM_EncoderForwardBackward/threads:1/bf16:0", "BM_EncoderForwardBackward",
        "HANDS_BENCH_BATCH=4");
}
// BM_TrainFrames runs `hands train`, whose progress lines once went to standard output.
TEST(BenchJson, UpdateWithTraining) {
  check(BENCH_UPDATE, "BM_TrainFrames", "BM_TrainFrames", "HANDS_BENCH_BATCH=16");
}

}  // namespace
