// The full agent step: physics with action repeat, then the tiled atlas draws every camera of
// every env — what training asks of the simulator per agent step. Reports agent-steps/s,
// frames/s (env steps, the paper's "frames") and images/s, with the per-stage split.
//
//   bench_step --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//              --benchmark_out=step.json --benchmark_out_format=json
// HANDS_BENCH_TASK=<task> picks another task (default button-press).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"
#include "render/atlas.hpp"

namespace {

std::string bench_task() {
  const char* t = std::getenv("HANDS_BENCH_TASK");
  return t ? t : "button-press";
}

void BM_AgentStep(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const int contexts = static_cast<int>(state.range(2));
  hands::ThreadLimit limit(threads);
  hands::envs::BatchConfig c;
  c.task = bench_task();
  c.num_envs = n;
  hands::envs::Batch batch(c);
  const std::vector<int> cams = {mj_name2id(batch.model(), mjOBJ_CAMERA, "h"),
                                 mj_name2id(batch.model(), mjOBJ_CAMERA, "3")};
  hands::render::AtlasConfig rc;
  rc.contexts = contexts;
  // Per-env looks (the cube suite's textures and distractor colours); nothing for Meta-World.
  const hands::envs::Task* task = &batch.task();
  rc.decorate = [task, m = batch.model()](const mjData* d, mjvScene* scn) { task->decorate_scene(m, d, scn); };
  hands::render::Atlas atlas(batch.model(), n, cams, rc);
  std::vector<float> a(static_cast<size_t>(n) * batch.action_dim());
  hands::Rng rng(3, 3);
  double physics = 0, render = 0;
  int64_t agent_steps = 0;
  for (auto _ : state) {
    for (float& v : a) v = 2.f * rng.uniform() - 1.f;
    hands::Stopwatch w;
    batch.step(a.data());
    physics += w.seconds();
    w.reset();
    atlas.draw(batch.data());
    render += w.seconds();
    agent_steps += n;
  }
  using benchmark::Counter;
  const double steps = static_cast<double>(agent_steps);
  state.counters["agent_steps_per_s"] = Counter(steps, Counter::kIsRate);
  state.counters["frames_per_s"] = Counter(steps * c.action_repeat, Counter::kIsRate);
  state.counters["images_per_s"] = Counter(steps * static_cast<double>(cams.size()), Counter::kIsRate);
  state.counters["physics_share"] = physics / (physics + render);
  state.counters["render_share"] = render / (physics + render);
}

BENCHMARK(BM_AgentStep)
    ->ArgNames({"envs", "threads", "contexts"})
    ->Args({32, 2, 1})
    ->Args({32, 2, 2})
    ->Args({64, 2, 2})
    ->MinTime(2.0)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
