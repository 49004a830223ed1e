// The full agent step: physics with action repeat, then the tiled atlas draws every camera of
// every env — what training asks of the simulator per agent step. Reports agent-steps/s,
// frames/s (env steps, the paper's "frames") and images/s, with the per-stage split.
//
//   bench_step --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//              --benchmark_out=step.json --benchmark_out_format=json
// HANDS_BENCH_TASK=<task> picks another task (default button-press).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <ctime>
#include <functional>
#include <memory>
#include <semaphore>
#include <string>
#include <thread>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"
#include "render/atlas.hpp"

namespace {

// CPU seconds used by the whole process (every thread): on a loaded machine a case with more
// runnable threads gets a larger share of the cores, so wall rates alone can flatter it.
double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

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
  const double cpu0 = process_cpu_seconds();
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
  state.counters["cpu_ms_per_batch_step"] = 1e3 * (process_cpu_seconds() - cpu0) / (steps / n);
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

// A thread that runs one job at a time, handed over by semaphores (no thread start per job).
class Helper {
 public:
  Helper()
      : thread_([this] {
          while (true) {
            go_.acquire();
            if (stop_) return;
            job_();
            done_.release();
          }
        }) {}
  ~Helper() {
    stop_ = true;
    go_.release();
    thread_.join();
  }
  void start(std::function<void()> job) {
    job_ = std::move(job);
    go_.release();
  }
  void wait() { done_.acquire(); }

 private:
  std::function<void()> job_;
  std::binary_semaphore go_{0}, done_{0};
  bool stop_ = false;
  std::thread thread_;
};

// Rendering overlapped with physics where the data flow allows it. In training the action of
// step t+1 is computed from the images of step t, so one env's render(t) cannot overlap its own
// physics(t+1). Two half-batches can: while half A is rendered, half B steps (its action came
// from its images of the previous phase), then the roles swap. Both halves are stepped and
// rendered once per agent step, as in BM_AgentStep; the ratio to BM_AgentStep at the same sizes
// (same run, interleaved) is what the overlap gains. Each half has its own atlas (`contexts`
// render threads each).
void BM_AgentStepOverlap(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const int contexts = static_cast<int>(state.range(2));
  hands::ThreadLimit limit(threads);
  std::vector<std::unique_ptr<hands::envs::Batch>> halves;
  std::vector<std::unique_ptr<hands::render::Atlas>> atlases;
  for (int h = 0; h < 2; ++h) {
    hands::envs::BatchConfig c;
    c.task = bench_task();
    c.num_envs = n / 2;
    c.first_env = h * (n / 2);
    halves.push_back(std::make_unique<hands::envs::Batch>(c));
    const mjModel* m = halves.back()->model();
    const std::vector<int> cams = {mj_name2id(m, mjOBJ_CAMERA, "h"), mj_name2id(m, mjOBJ_CAMERA, "3")};
    hands::render::AtlasConfig rc;
    rc.contexts = contexts;
    atlases.push_back(std::make_unique<hands::render::Atlas>(m, n / 2, cams, rc));
  }
  const int a_dim = halves[0]->action_dim();
  std::vector<float> a(static_cast<size_t>(n / 2) * a_dim);
  hands::Rng rng(3, 3);
  Helper helper;
  for (int h = 0; h < 2; ++h) atlases[h]->draw(halves[h]->data());  // first observations
  int64_t agent_steps = 0;
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) {
    for (int h = 0; h < 2; ++h) {
      // Render half h (its state after its last step) while the other half steps.
      hands::render::Atlas* at = atlases[h].get();
      hands::envs::Batch* mine = halves[h].get();
      helper.start([at, mine] { at->draw(mine->data()); });
      for (float& v : a) v = 2.f * rng.uniform() - 1.f;
      halves[1 - h]->step(a.data());
      helper.wait();
    }
    agent_steps += n;
  }
  using benchmark::Counter;
  const double steps = static_cast<double>(agent_steps);
  state.counters["agent_steps_per_s"] = Counter(steps, Counter::kIsRate);
  state.counters["frames_per_s"] = Counter(steps * halves[0]->config().action_repeat, Counter::kIsRate);
  state.counters["images_per_s"] = Counter(steps * 2.0, Counter::kIsRate);
  state.counters["cpu_ms_per_batch_step"] = 1e3 * (process_cpu_seconds() - cpu0) / (steps / n);
}

BENCHMARK(BM_AgentStepOverlap)
    ->ArgNames({"envs", "threads", "contexts"})
    ->Args({32, 2, 1})
    ->Args({32, 2, 2})
    ->MinTime(2.0)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
