// The learner end to end: DrQ-v2 updates/s at batch 256 (84 x 84, the paper's sizes) for h+p,
// h+3+p and h+3+p+vib3 in fp32 (bf16:0) and bf16 (bf16:1, every layer's products in bf16), next
// to the rate the update's FLOP count allows at the peak measured in the same run (FMA peak for
// fp32, bf16 dot-product peak for bf16); the same-run fp32 / bf16 ratio (BM_UpdatePrecision);
// where an update's time goes, layer by layer (BM_UpdateBreakdown); batched acting (actor
// forward for N envs); training frames/s end to end; and direct vs Winograd convolutions
// interleaved in one agent (BM_UpdateConv), and the bf16 pipeline against bf16 per call
// (BM_UpdateBf16Pipeline), and the ReLU backward fused into the input gradient against a separate
// pass (BM_UpdateFusedRelu). BM_Update follows HANDS_CONV (the label says which).
//
//   bench_update --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
//                --benchmark_out=update.json --benchmark_out_format=json
// HANDS_BENCH_BATCH=<n> changes the update batch (default 256).
//
// BM_Update counters: updates_per_s; GFLOP_per_update = the FLOPs the update executes (after
// Winograd, Agent::update_flops_executed) and direct_GFLOP_per_update = the same update counted
// as direct convolutions (Agent::update_flops, the count of the README's older tables); GFLOPS
// and direct_GFLOPS (those x rate); peak_GFLOPS (FMA peak, or bf16 peak for bf16, of the ISA in
// use on the same threads, measured just before); fp32_peak_GFLOPS; bound_updates_per_s =
// peak / executed FLOPs; direct_bound_updates_per_s = peak / direct FLOPs (updates_per_s over
// it is the README's "% of bound", comparable with the direct-only tables).
// bf16 on a table without bf16 is skipped.
#include <benchmark/benchmark.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/args.hpp"
#include "core/redirect.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "learn/agents/dac.hpp"
#include "learn/agents/drq.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/kernels/profile.hpp"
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
                 hands::kernels::conv_algo_name(hands::kernels::conv_algo(cfg.precision)));
  using benchmark::Counter;
  const double flops = agent.update_flops_executed(hands::kernels::conv_algo(cfg.precision));
  const double direct = agent.update_flops();
  state.counters["updates_per_s"] = Counter(double(updates), Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(updates) * flops * 1e-9, Counter::kIsRate);
  state.counters["direct_GFLOPS"] = Counter(double(updates) * direct * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak;
  state.counters["fp32_peak_GFLOPS"] = fp32_peak;
  state.counters["GFLOP_per_update"] = flops * 1e-9;
  state.counters["direct_GFLOP_per_update"] = direct * 1e-9;
  state.counters["bound_updates_per_s"] = peak / (flops * 1e-9);
  state.counters["direct_bound_updates_per_s"] = peak / (direct * 1e-9);
}

// The studies' own scale (sweeps/reach-hard-small.toml and the reduced studies of
// docs/studies): 32 x 32 images, batch 64, hidden 256, feature 50, one thread per run (two runs
// side by side on the 2 cores), for h+p (preset 0) and h+3+p+vib3 (preset 2), fp32 and bf16,
// against the FLOP bound of the peak measured in the same run on one thread. runs_per_hour_2cores
// = the 40 000-frame main-job run's updates (update_every=1: 20 000 minus the 1 000 seed steps),
// two runs at once, at this rate — the update's share only (acting, physics and rendering add to it).
void BM_UpdateStudy(benchmark::State& state) {
  const bool bf16 = state.range(1) != 0;
  if (bf16 && !hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  hands::ThreadLimit limit(1);
  AgentConfig cfg;
  cfg.spec = hands::learn::agent_preset(kPresets[state.range(0)], hands::learn::task_regularisers("reach-hard"));
  cfg.height = cfg.width = 32;
  cfg.batch = 64;
  cfg.hidden = 256;
  cfg.lr = 3e-4;
  cfg.precision = bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32;
  Agent agent(cfg);
  auto replay = random_replay(cfg);
  hands::Rng rng(2, 2);
  const double peak = peak_gflops(1, bf16);
  int64_t updates = 0;
  hands::Stopwatch clock;
  for (auto _ : state) {
    agent.update(*replay, rng, 100000, updates);
    ++updates;
  }
  const double seconds = clock.seconds();
  state.SetLabel(std::string(kPresets[state.range(0)]) + " 32x32 batch 64 hidden 256 1 thread " +
                 hands::kernels::isa_name(hands::kernels::table().isa) + " " +
                 hands::kernels::precision_name(cfg.precision) + " conv=" +
                 hands::kernels::conv_algo_name(hands::kernels::conv_algo(cfg.precision)));
  using benchmark::Counter;
  const double flops = agent.update_flops_executed(hands::kernels::conv_algo(cfg.precision));
  const double direct = agent.update_flops();
  const double rate = double(updates) / std::max(seconds, 1e-9);
  state.counters["updates_per_s"] = Counter(double(updates), Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(updates) * flops * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak;
  state.counters["GFLOP_per_update"] = flops * 1e-9;
  state.counters["direct_GFLOP_per_update"] = direct * 1e-9;
  state.counters["bound_updates_per_s"] = peak / (flops * 1e-9);
  state.counters["direct_bound_updates_per_s"] = peak / (direct * 1e-9);
  state.counters["runs_per_hour_2cores"] = 2.0 * 3600.0 * rate / 19000.0;
}

// The common end of the DrQ and DAC update benches: `agent.update` in the timing loop, then the
// label and the updates/s, GFLOP/s and bound counters against the peak measured before the loop.
template <class AgentT>
void time_updates(benchmark::State& state, AgentT& agent, const hands::learn::Replay& replay, hands::Rng& rng,
                  int threads, bool bf16, const std::string& label) {
  const double peak = peak_gflops(threads, bf16);
  int64_t updates = 0;
  for (auto _ : state) {
    agent.update(replay, rng, 100000, updates);
    ++updates;
  }
  state.SetLabel(label + " " + hands::kernels::isa_name(hands::kernels::table().isa) + " " +
                 hands::kernels::precision_name(bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32) +
                 " batch=" + std::to_string(agent.config().batch));
  using benchmark::Counter;
  const double flops = agent.update_flops();
  state.counters["updates_per_s"] = Counter(double(updates), Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(updates) * flops * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak;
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
  time_updates(state, agent, *replay, rng, threads, bf16, std::string("drq ") + presets[state.range(0)]);
}

// DAC updates/s at the paper's batch 512 (HANDS_BENCH_DAC_BATCH), 84 x 84, for h and 3 in fp32
// and bf16, against the FLOP bound at the peak measured in the same run: B policy transitions
// (a 1-step replay with terminal episodes, so absorbing rows occur) and B expert ones from 25
// random demonstrations; every other update steps the actor and the targets.
void BM_UpdateDac(benchmark::State& state) {
  const char* presets[] = {"h", "3"};
  const int threads = static_cast<int>(state.range(1));
  const bool bf16 = state.range(2) != 0;
  if (bf16 && !hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  hands::ThreadLimit limit(threads);
  hands::learn::DacConfig cfg = hands::learn::dac_preset(presets[state.range(0)]);
  const char* env = std::getenv("HANDS_BENCH_DAC_BATCH");
  cfg.batch = env && *env ? std::atoi(env) : 512;
  cfg.precision = bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32;
  hands::Rng drng(3, 3);
  const hands::learn::Demos demos =
      hands::learn::random_demos(drng, {"h", "3"}, 25, 16, cfg.height, cfg.width, cfg.action_dim);
  hands::learn::DacAgent agent(cfg, demos);
  hands::learn::ReplayConfig rc;
  rc.capacity = 2 * 300;
  rc.num_envs = 2;
  rc.cameras = 1;
  rc.nstep = 1;
  auto replay = std::make_unique<hands::learn::Replay>(rc, (fs::temp_directory_path() / "hands_bench_update_dac.bin").string());
  hands::Rng rng(1, 1);
  {
    // 300 steps per env; env 0's episodes end with a terminal observation (a success) before
    // steps 20, 35, 100 and 200, so absorbing rows occur.
    std::vector<uint8_t> frames(size_t(2) * 3 * cfg.height * cfg.width);
    std::vector<float> proprio(2 * rc.proprio_dim), actions(2 * size_t(rc.action_dim)), rewards(2);
    for (int t = 0; t < 300; ++t) {
      for (auto& v : frames) v = static_cast<uint8_t>(rng.next_u32() & 0xff);
      for (auto& v : actions) v = 2.f * rng.uniform() - 1.f;
      const bool restart = t == 20 || t == 35 || t == 100 || t == 200;
      const bool end = t == 19 || t == 34 || t == 99 || t == 199;
      const uint8_t first[2] = {uint8_t(t == 0 || restart), uint8_t(t == 0)};
      const uint8_t terminal[2] = {uint8_t(end), 0};
      replay->add(frames.data(), proprio.data(), actions.data(), rewards.data(), first, terminal);
    }
  }
  time_updates(state, agent, *replay, rng, threads, bf16, std::string("dac ") + presets[state.range(0)]);
}

AgentConfig bench_config(int preset, bool bf16) {
  AgentConfig cfg;
  cfg.spec = hands::learn::agent_preset(kPresets[preset], hands::learn::task_regularisers("soccer"));
  cfg.batch = bench_batch();
  cfg.precision = bf16 ? hands::kernels::Precision::bf16 : hands::kernels::Precision::fp32;
  return cfg;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// fp32 and bf16 agents of one preset side by side in one process, one update each per
// iteration, alternating which goes first, so both see the same machine load. Counters:
// fp32_updates_per_s, bf16_updates_per_s (updates / total time of each) and bf16_over_fp32
// (median over iterations of the per-iteration speed ratio). Arg: preset index, 2 threads.
void BM_UpdatePrecision(benchmark::State& state) {
  if (!hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  hands::ThreadLimit limit(2);
  const int preset = static_cast<int>(state.range(0));
  Agent a32(bench_config(preset, false)), a16(bench_config(preset, true));
  auto replay = random_replay(a32.config());
  hands::Rng r32(2, 2), r16(2, 2);
  int64_t n32 = 0, n16 = 0;
  auto run = [&](bool bf16) {
    hands::Stopwatch w;
    if (bf16) {
      a16.update(*replay, r16, 100000, n16++);
    } else {
      a32.update(*replay, r32, 100000, n32++);
    }
    return w.seconds();
  };
  run(false);  // warm-up: first touch of both agents' buffers
  run(true);
  n32 = n16 = 0;
  double t32 = 0, t16 = 0;
  std::vector<double> ratio;
  bool bf16_first = false;
  for (auto _ : state) {
    double s32, s16;
    if (bf16_first) {
      s16 = run(true);
      s32 = run(false);
    } else {
      s32 = run(false);
      s16 = run(true);
    }
    bf16_first = !bf16_first;
    t32 += s32;
    t16 += s16;
    ratio.push_back(s32 / s16);
  }
  state.counters["fp32_updates_per_s"] = double(n32) / t32;
  state.counters["bf16_updates_per_s"] = double(n16) / t16;
  state.counters["bf16_over_fp32"] = median(ratio);
  state.SetLabel(std::string(kPresets[preset]) + " " + hands::kernels::isa_name(hands::kernels::table().isa) +
                 " conv=" + hands::kernels::conv_algo_name(hands::kernels::conv_algo()) + " (fp32) / " +
                 hands::kernels::conv_algo_name(hands::kernels::conv_algo(hands::kernels::Precision::bf16)) + " (bf16)");
}

// Where an update's time goes: kernels/profile.hpp on, one warm-up update, then the timed
// ones. Counters "ms <section>": wall ms per update of each layer / stage (both cameras' layers
// of one name add up), "ms other" = the update's wall time not inside a section (VIB sampling,
// concatenations, losses, zeroing gradients, the driver), "ms total"; and "cpu% <section>" for
// the sections timed inside the threads (bf16 conversion and packing of weights and of
// activations): their thread-summed time over (wall time x threads), i.e. the share of the
// machine they take. Args: preset index, bf16, 2 threads.
void BM_UpdateBreakdown(benchmark::State& state) {
  const bool bf16 = state.range(1) != 0;
  if (bf16 && !hands::kernels::bf16_supported(hands::kernels::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  constexpr int kThreads = 2;
  hands::ThreadLimit limit(kThreads);
  namespace prof = hands::kernels::profile;
  Agent agent(bench_config(static_cast<int>(state.range(0)), bf16));
  auto replay = random_replay(agent.config());
  hands::Rng rng(2, 2);
  int64_t updates = 0;
  agent.update(*replay, rng, 100000, updates++);  // warm-up (first touch)
  prof::reset();
  prof::set_enabled(true);
  double wall = 0;
  int64_t timed = 0;
  for (auto _ : state) {
    hands::Stopwatch w;
    agent.update(*replay, rng, 100000, updates++);
    wall += w.seconds();
    ++timed;
  }
  prof::set_enabled(false);
  const std::vector<prof::Entry> entries = prof::snapshot();
  double inside = 0;
  for (const prof::Entry& e : entries) {
    if (e.cpu) {
      state.counters["cpu% " + e.name] = 100.0 * e.seconds / (wall * kThreads);
    } else {
      state.counters["ms " + e.name] = 1e3 * e.seconds / double(timed);
      inside += e.seconds;
    }
  }
  state.counters["ms other"] = 1e3 * (wall - inside) / double(timed);
  state.counters["ms total"] = 1e3 * wall / double(timed);
  state.SetLabel(std::string(kPresets[state.range(0)]) + " " + hands::kernels::precision_name(agent.config().precision) +
                 " conv=" + hands::kernels::conv_algo_name(hands::kernels::conv_algo(agent.config().precision)));
}

// Old path (A) against new path (B) in one agent, interleaved: each iteration runs 2 updates
// with A's switches and 2 with B's, alternating which goes first, so both see the same machine
// load. Counters: A_updates_per_s, B_updates_per_s (total updates / total time of each) and
// speedup = B over A (median over iterations of the per-iteration ratio).
void ab_updates(benchmark::State& state, const AgentConfig& cfg, const std::function<void()>& set_a,
                const std::function<void()>& set_b, const std::function<void()>& restore,
                const std::string& label) {
  hands::ThreadLimit limit(2);
  Agent agent(cfg);
  auto replay = random_replay(cfg);
  hands::Rng rng(2, 2);
  int64_t updates = 0;
  double t_a = 0.0, t_b = 0.0;
  int64_t n_a = 0, n_b = 0;
  std::vector<double> ratio;
  constexpr int kPer = 2;
  auto run = [&](const std::function<void()>& set) {
    set();
    hands::Stopwatch w;
    for (int i = 0; i < kPer; ++i) agent.update(*replay, rng, 100000, updates++);
    return w.seconds();
  };
  run(set_b);  // warm-up: first touch of both paths' scratch
  run(set_a);
  bool b_first = false;
  for (auto _ : state) {
    double ta, tb;
    if (b_first) {
      tb = run(set_b);
      ta = run(set_a);
    } else {
      ta = run(set_a);
      tb = run(set_b);
    }
    b_first = !b_first;
    t_a += ta;
    t_b += tb;
    n_a += kPer;
    n_b += kPer;
    ratio.push_back(ta / tb);
  }
  restore();
  state.counters["A_updates_per_s"] = double(n_a) / t_a;
  state.counters["B_updates_per_s"] = double(n_b) / t_b;
  state.counters["speedup"] = median(ratio);
  state.SetLabel(label + " " + hands::kernels::isa_name(hands::kernels::table().isa) +
                 " batch=" + std::to_string(cfg.batch));
}

// A = direct, B = Winograd F(4x4) for conv2-4 (in bf16: forward and input gradient, the
// weight gradient stays direct). Args: preset index, bf16.
void BM_UpdateConv(benchmark::State& state) {
  namespace kn = hands::kernels;
  const bool bf16 = state.range(1) != 0;
  if (bf16 && !kn::bf16_supported(kn::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  const kn::Precision p = bf16 ? kn::Precision::bf16 : kn::Precision::fp32;
  const kn::ConvAlgo before = kn::conv_algo(p);
  ab_updates(state, bench_config(static_cast<int>(state.range(0)), bf16),
             [p] { kn::set_conv_algo(kn::ConvAlgo::direct, p); },
             [p] { kn::set_conv_algo(kn::ConvAlgo::winograd4, p); },
             [before, p] { kn::set_conv_algo(before, p); },
             std::string(kPresets[state.range(0)]) + " " + kn::precision_name(p) +
                 " A=direct B=winograd4");
}

// A = bf16 per call (every layer converts its fp32 input), B = the bf16 pipeline (activations
// stay bf16 between the encoder's layers). Arg: preset index.
void BM_UpdateBf16Pipeline(benchmark::State& state) {
  namespace kn = hands::kernels;
  if (!kn::bf16_supported(kn::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  const bool before = kn::bf16_pipeline();
  ab_updates(state, bench_config(static_cast<int>(state.range(0)), true),
             [] { kn::set_bf16_pipeline(false); }, [] { kn::set_bf16_pipeline(true); },
             [before] { kn::set_bf16_pipeline(before); },
             std::string(kPresets[state.range(0)]) + " bf16 A=per-call B=pipeline");
}

// A = input gradient then a separate ReLU-backward pass, B = the ReLU backward fused into the
// input gradient's tasks (conv3x3_backward_input_relu). Args: preset index, bf16.
void BM_UpdateFusedRelu(benchmark::State& state) {
  namespace kn = hands::kernels;
  const bool bf16 = state.range(1) != 0;
  if (bf16 && !kn::bf16_supported(kn::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  const bool before = kn::fused_relu_backward();
  ab_updates(state, bench_config(static_cast<int>(state.range(0)), bf16),
             [] { kn::set_fused_relu_backward(false); }, [] { kn::set_fused_relu_backward(true); },
             [before] { kn::set_fused_relu_backward(before); },
             std::string(kPresets[state.range(0)]) + (bf16 ? " bf16" : " fp32") +
                 " conv=" + kn::conv_algo_name(kn::conv_algo(bf16 ? kn::Precision::bf16 : kn::Precision::fp32)) + " A=relu pass B=fused");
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
BENCHMARK(BM_UpdateStudy)->ArgNames({"preset", "bf16"})->ArgsProduct({{0, 2}, {0, 1}})->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();
BENCHMARK(BM_UpdatePrecision)->ArgName("preset")->DenseRange(0, 2)->Iterations(6)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_UpdateBreakdown)->ArgNames({"preset", "bf16"})->ArgsProduct({{0, 1, 2}, {0, 1}})->Iterations(3)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_UpdateDrq)->ArgNames({"preset", "threads", "bf16"})->ArgsProduct({{0, 1}, {2}, {0, 1}})->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();
BENCHMARK(BM_UpdateDac)->ArgNames({"preset", "threads", "bf16"})->ArgsProduct({{0, 1}, {2}, {0, 1}})->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();
BENCHMARK(BM_UpdateConv)->ArgNames({"preset", "bf16"})->ArgsProduct({{2}, {0, 1}})->Iterations(6)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_UpdateFusedRelu)->ArgNames({"preset", "bf16"})->ArgsProduct({{2}, {0, 1}})->Iterations(6)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_UpdateBf16Pipeline)->ArgName("preset")->Arg(2)->Iterations(6)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(BM_Act)->ArgName("envs")->Arg(8)->Arg(32)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TrainFrames)->ArgName("envs")->Arg(8)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
