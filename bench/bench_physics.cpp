// Physics benchmark: env-steps/s of envs::Batch for N = 1, 8, 32, 128 envs on 1 and 2 threads,
// next to the raw single-thread mj_step rate of the same scene measured in the same run.
//
// The raw loop is what a hand-written single env would do: one mjData, the mocap moved by a
// random action every frame_skip steps, nothing else. The batch adds everything an env step
// needs (clip, hand box, gripper, reward, success, proprio, auto-reset with its 50-step hold) and
// runs envs in parallel. Counters:
//   env_steps_per_s   env steps (action repeat counted) per second
//   target            0.85 x threads x raw_mj_steps_per_s / frame_skip (DESIGN.md "fast")
//   vs_target         env_steps_per_s / target (>= 1 meets it)
//   vs_raw            env_steps_per_s / (threads x raw / frame_skip): the batch's efficiency
//
//   bench_physics --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//                 --benchmark_out=physics.json --benchmark_out_format=json
// HANDS_BENCH_TASK=<task> picks another task (default button-press).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"

namespace {

using hands::envs::Batch;
using hands::envs::BatchConfig;

std::string bench_task() {
  const char* t = std::getenv("HANDS_BENCH_TASK");
  return t ? t : "button-press";
}

double g_raw_rate = 0;  // mj_step/s of the raw loop, measured in main() before the cases run

void random_actions(std::vector<float>& a, hands::Rng& rng) {
  for (float& v : a) v = 2.f * rng.uniform() - 1.f;
}

// One env stepped by hand: the mocap and gripper driven by a random action, then frame_skip
// mj_steps — the same controls the batch applies, without anything else.
struct RawLoop {
  Batch batch{[] {
    BatchConfig c;
    c.task = bench_task();
    c.num_envs = 1;
    return c;
  }()};  // for the model, the robot's handles and a settled start state
  mjData* d = mj_copyData(nullptr, batch.model(), batch.data()[0]);
  hands::Rng rng{1, 1};
  ~RawLoop() { mj_deleteData(d); }

  int step() {
    const auto& info = batch.task().info();
    const int skip = batch.config().frame_skip;
    if (info.control == hands::envs::Control::EndEffector) {
      // The cube suite: the task's own end-effector control, applied before every substep.
      float a[4];
      for (float& v : a) v = 2.f * rng.uniform() - 1.f;
      for (int s = 0; s < skip; ++s) {
        batch.task().apply_action(batch.model(), d, batch.robot(), a, s, skip, batch.config().drift);
        mj_step(batch.model(), d);
      }
      return skip;
    }
    for (int k = 0; k < 3; ++k) {
      mjtNum& p = d->mocap_pos[3 * batch.robot().mocap + k];
      p = std::clamp(p + 0.01 * (2.0 * rng.uniform() - 1.0), info.hand_low[k], info.hand_high[k]);
    }
    const mjtNum grip = 2.0 * rng.uniform() - 1.0;
    d->ctrl[batch.robot().finger_ctrl[0]] = grip;
    d->ctrl[batch.robot().finger_ctrl[1]] = grip;
    for (int s = 0; s < skip; ++s) mj_step(batch.model(), d);
    return skip;
  }
};

void BM_RawMjStep(benchmark::State& state) {
  RawLoop raw;
  int64_t steps = 0;
  for (auto _ : state) steps += raw.step();
  state.counters["mj_steps_per_s"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsRate);
}

void BM_BatchPhysics(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  hands::ThreadLimit limit(threads);
  BatchConfig c;
  c.task = bench_task();
  c.num_envs = n;
  Batch batch(c);
  std::vector<float> a(static_cast<size_t>(n) * batch.action_dim());
  hands::Rng rng(2, 2);
  int64_t env_steps = 0;
  hands::Stopwatch watch;
  for (auto _ : state) {
    random_actions(a, rng);
    batch.step(a.data());
    env_steps += int64_t{n} * c.action_repeat;
  }
  const double rate = static_cast<double>(env_steps) / watch.seconds();
  state.counters["env_steps_per_s"] =
      benchmark::Counter(static_cast<double>(env_steps), benchmark::Counter::kIsRate);
  if (g_raw_rate > 0) {
    const double ideal = threads * g_raw_rate / batch.config().frame_skip;  // the task's
    state.counters["target"] = 0.85 * ideal;
    state.counters["vs_raw"] = rate / ideal;
    state.counters["vs_target"] = rate / (0.85 * ideal);
  }
  state.counters["threads"] = threads;
  state.counters["instabilities"] = static_cast<double>(batch.instabilities());
}

// The raw rate the batch cases are normalised by (one second, single thread).
void measure_raw_rate() {
  RawLoop raw;
  int64_t steps = 0;
  hands::Stopwatch watch;
  while (watch.seconds() < 1.0) steps += raw.step();
  g_raw_rate = static_cast<double>(steps) / watch.seconds();
}

BENCHMARK(BM_RawMjStep)->MinTime(1.0)->UseRealTime();
BENCHMARK(BM_BatchPhysics)
    ->ArgNames({"envs", "threads"})
    ->ArgsProduct({{1, 8, 32, 128}, {1, 2}})
    ->MinTime(1.0)
    ->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  measure_raw_rate();
  benchmark::AddCustomContext("raw_mj_steps_per_s", std::to_string(g_raw_rate));
  benchmark::AddCustomContext("task", bench_task());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
