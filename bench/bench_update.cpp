// The learner end to end: DrQ-v2 updates/s at batch 256 (84 x 84, the paper's sizes) for h+p,
// h+3+p and h+3+p+vib3 in fp32 (bf16:0) and bf16 (bf16:1, every layer's products in bf16), next
// to the rate the update's FLOP count allows at the peak measured in the same run (FMA peak for
// fp32, bf16 dot-product peak for bf16); batched acting (actor forward for N envs); and training
// frames/s end to end; and direct vs Winograd convolutions interleaved in one agent
// (BM_UpdateConv). BM_Update follows HANDS_CONV (direct by default; the label says which).
//
//   bench_update --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
//                --benchmark_out=update.json --benchmark_out_format=json
// HANDS_BENCH_BATCH=<n> changes the update batch (default 256).
//
// Counters: updates_per_s; GFLOPS (update FLOPs x rate); peak_GFLOPS (FMA peak, or bf16 peak
// for bf16, of the ISA in use on the same threads, measured just before); fp32_peak_GFLOPS;
// bound_updates_per_s = peak / FLOPs per update. bf16 on a table without bf16 is skipped.
#include <benchmark/benchmark.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/args.hpp"
#include "core/redirect.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "learn/agents/drq.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/replay/replay.hpp"
#include "tools/train.hpp"

namespace {

namespace fs = std::filesystem;
using hands::learn::Agent;
using hands::learn::AgentConfig;

int bench_batch() {
  const char* env = std::getenv("HANDS_BENCH_BATCH");
  return env && *env ? std::atoi(env) : 256;
}

// GFLOP/s of the FMA peak microkernel (or the bf16 one) of the process's ISA on `threads`
// oneTBB workers.
double peak_gflops(int threads, bool bf16) {
  const auto& k = hands::kernels::table();
  std::vector<double> flops(static_cast<size_t>(threads));
  double (*peak)(int64_t) = bf16 ? k.bf16_peak : k.fma_peak;
  hands::Stopwatch w;
  tbb::parallel_for(0, threads, [&](int t) { flops[static_cast<size_t>(t)] = peak(bf16 ? 10'000'000 : 20'000'000); },
                    tbb::simple_partitioner());
  const double s = w.seconds();
  double total = 0;
  for (double f : flops) total += f;
  return total / s * 1e-9;
}

// A replay of 2 envs with random frames and rewards, enough for any batch.
std::unique_ptr<hands::learn::Replay> random_replay(const AgentConfig& a) {
  hands::learn::ReplayConfig c;
  c.capacity = 2 * 300;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.spec.cameras.size());
  c.height = a.height;
  c.width = a.width;
  auto r = std::make_unique<hands::learn::Replay>(c, (fs::temp_directory_path() / "hands_bench_update.bin").string());
  hands::Rng rng(1, 1);
  hands::learn::fill_random(*r, rng, 300, {100, 200});
  return r;
}

const char* kPresets[] = {"h+p", "h+3+p", "h+3+p+vib3"};

void BM_Update(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(1));
  const bool bf16 = state.range(2) != 0;
  if (bf16 && !hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  hands::ThreadLimit limit(threads);
  AgentConfig cfg;
  cfg.spec = hands::learn::agent_preset(kPresets[state.range(0)], hands::learn::task_regularisers("soccer"));
  cfg.batch = bench_batch();
  cfg.precision = bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32;
  Agent agent(cfg);
  auto replay = random_replay(cfg);
  hands::Rng rng(2, 2);
  const double peak = peak_gflops(threads, bf16);
  const double fp32_peak = bf16 ? peak_gflops(threads, false) : peak;
  int64_t updates = 0;
  for (auto _ : state) {
    agent.update(*replay, rng, 100000, updates);
    ++updates;
  }
  state.SetLabel(std::string(kPresets[state.range(0)]) + " " + hands::kernels::isa_name(hands::kernels::table().isa) +
                 " " + hands::kernels::precision_name(cfg.precision) + " conv=" +
                 hands::kernels::conv_algo_name(hands::kernels::conv_algo()));
  using benchmark::Counter;
  const double flops = agent.update_flops();
  state.counters["updates_per_s"] = Counter(double(updates), Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(updates) * flops * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak;
  state.counters["fp32_peak_GFLOPS"] = fp32_peak;
  state.counters["GFLOP_per_update"] = flops * 1e-9;
  state.counters["bound_updates_per_s"] = peak / (flops * 1e-9);
}

// DrQ (SAC) updates/s at its batch 128 (HANDS_BENCH_DRQ_BATCH), 84 x 84, for h+p and 3+p in fp32
// and bf16, against the FLOP bound at the peak measured in the same run (as BM_Update). Update
// indices run on, so every other update steps the actor and the target (update_flops() averages
// the same way).
void BM_UpdateDrq(benchmark::State& state) {
  const char* presets[] = {"h+p", "3+p"};
  const int threads = static_cast<int>(state.range(1));
  const bool bf16 = state.range(2) != 0;
  if (bf16 && !hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  hands::ThreadLimit limit(threads);
  hands::learn::DrqConfig cfg = hands::learn::drq_preset(presets[state.range(0)]);
  const char* env = std::getenv("HANDS_BENCH_DRQ_BATCH");
  cfg.batch = env && *env ? std::atoi(env) : 128;
  cfg.precision = bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32;
  hands::learn::DrqAgent agent(cfg);
  AgentConfig shape;  // the replay's shape: one camera, 84 x 84
  shape.spec.cameras = cfg.cameras;
  auto replay = random_replay(shape);
  hands::Rng rng(2, 2);
  const double peak = peak_gflops(threads, bf16);
  int64_t updates = 0;
  for (auto _ : state) {
    agent.update(*replay, rng, 100000, updates);
    ++updates;
  }
  state.SetLabel(std::string("drq ") + presets[state.range(0)] + " " + hands::kernels::isa_name(hands::kernels::table().isa) +
                 " " + hands::kernels::precision_name(cfg.precision) + " batch=" + std::to_string(cfg.batch));
  using benchmark::Counter;
  const double flops = agent.update_flops();
  state.counters["updates_per_s"] = Counter(double(updates), Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(updates) * flops * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak;
  state.counters["GFLOP_per_update"] = flops * 1e-9;
  state.counters["bound_updates_per_s"] = peak / (flops * 1e-9);
}

// Direct vs Winograd convolutions (conv2-4, fp32) in one agent, interleaved: each iteration
// runs 2 updates with set_conv_algo(direct) and 2 with winograd (F(4x4)), alternating which
// goes first, so both see the same machine load. Counters: direct_updates_per_s,
// winograd_updates_per_s (total updates / total time of each), speedup (median over iterations
// of the per-iteration ratio). Arg: preset index (kPresets), 2 threads, fp32.
void BM_UpdateConv(benchmark::State& state) {
  hands::ThreadLimit limit(2);
  AgentConfig cfg;
  cfg.spec = hands::learn::agent_preset(kPresets[state.range(0)], hands::learn::task_regularisers("soccer"));
  cfg.batch = bench_batch();
  Agent agent(cfg);
  auto replay = random_replay(cfg);
  hands::Rng rng(2, 2);
  namespace kn = hands::kernels;
  const kn::ConvAlgo before = kn::conv_algo();
  int64_t updates = 0;
  double t_direct = 0.0, t_wino = 0.0;
  int64_t n_direct = 0, n_wino = 0;
  std::vector<double> ratio;
  constexpr int kPer = 2;
  auto run = [&](kn::ConvAlgo a) {
    kn::set_conv_algo(a);
    hands::Stopwatch w;
    for (int i = 0; i < kPer; ++i) agent.update(*replay, rng, 100000, updates++);
    return w.seconds();
  };
  run(kn::ConvAlgo::winograd4);  // warm-up: first-touch of both paths' scratch
  run(kn::ConvAlgo::direct);
  bool wino_first = false;
  for (auto _ : state) {
    double td, tw;
    if (wino_first) {
      tw = run(kn::ConvAlgo::winograd4);
      td = run(kn::ConvAlgo::direct);
    } else {
      td = run(kn::ConvAlgo::direct);
      tw = run(kn::ConvAlgo::winograd4);
    }
    wino_first = !wino_first;
    t_direct += td;
    t_wino += tw;
    n_direct += kPer;
    n_wino += kPer;
    ratio.push_back(td / tw);
  }
  kn::set_conv_algo(before);
  std::sort(ratio.begin(), ratio.end());
  state.counters["direct_updates_per_s"] = double(n_direct) / t_direct;
  state.counters["winograd_updates_per_s"] = double(n_wino) / t_wino;
  state.counters["speedup"] = ratio.empty() ? 0.0 : ratio[ratio.size() / 2];
  state.SetLabel(std::string(kPresets[state.range(0)]) + " " + kn::isa_name(kn::table().isa) +
                 " fp32 batch=" + std::to_string(cfg.batch));
}

// Batched acting: one actor forward (encoders + trunk + policy) for N envs on their stacks.
void BM_Act(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  hands::ThreadLimit limit(2);
  AgentConfig cfg;
  cfg.spec = hands::learn::agent_preset("h+3+p+vib3", hands::learn::task_regularisers("soccer"));
  cfg.max_act_batch = n;
  Agent agent(cfg);
  const size_t frame = 3 * 84 * 84;
  std::vector<uint8_t> frames(static_cast<size_t>(n) * 2 * 3 * frame, 77);
  std::vector<const uint8_t*> ptrs(static_cast<size_t>(n) * 2 * 3);
  for (size_t i = 0; i < ptrs.size(); ++i) ptrs[i] = frames.data() + i * frame;
  std::vector<float> proprio(static_cast<size_t>(n) * 12, 0.1f), actions(static_cast<size_t>(n) * 4);
  uint64_t counter = 0;
  for (auto _ : state) {
    agent.act(actions.data(), ptrs.data(), proprio.data(), n, 1000, false, counter++);
    benchmark::DoNotOptimize(actions.data());
  }
  state.counters["env_actions_per_s"] = benchmark::Counter(double(n) * double(counter), benchmark::Counter::kIsRate);
}

// `hands train` end to end at the paper's sizes (84 x 84, batch HANDS_BENCH_BATCH, hidden 1024)
// for h+3+p+vib3 over 400 seed frames and 400 learning frames (100 updates).
void BM_TrainFrames(benchmark::State& state) {
  const std::string dir = (fs::temp_directory_path() / "hands_bench_train").string();
  double frames = 0;
  for (auto _ : state) {
    fs::remove_all(dir);
    hands::Args a = hands::tools::train_args();
    a.parse({"task=button-press", "agent=h+3+p+vib3", "frames=800", "seed_frames=400",
             "eval_every=100000", "eval_episodes=1", "envs=" + std::to_string(state.range(0)),
             "batch=" + std::to_string(bench_batch()), "replay_capacity=4000", "run_dir=" + dir});
    {
      const hands::StdoutToStderr quiet;
      hands::tools::train(a);
    }
    frames += 800;
  }
  state.counters["frames_per_s"] = benchmark::Counter(frames, benchmark::Counter::kIsRate);
}

BENCHMARK(BM_Update)->ArgNames({"preset", "threads", "bf16"})->ArgsProduct({{0, 1, 2}, {2}, {0, 1}})->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();
BENCHMARK(BM_UpdateDrq)->ArgNames({"preset", "threads", "bf16"})->ArgsProduct({{0, 1}, {2}, {0, 1}})->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();
BENCHMARK(BM_UpdateConv)->ArgName("preset")->Arg(2)->Iterations(6)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_Act)->ArgName("envs")->Arg(8)->Arg(32)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TrainFrames)->ArgName("envs")->Arg(8)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
