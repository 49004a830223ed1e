// The DAgger ResNet-18 policy (issue 16) at the paper's sizes: training steps/s at batch 256,
// 84 x 84 (zero grads, forward with BatchNorm on batch statistics, backward, Adam), in fp32 and
// bf16, against the rate its FLOP count allows at the peak measured in the same run (FMA for
// fp32, VDPBF16PS for bf16); fp32 and bf16 steps alternating in one process for their ratio
// (BM_ResNetPrecision); each distinct convolution's forward, input gradient and weight gradient
// with its own % of that peak (where the time goes), in either precision; and whether a step on
// 1 and on 2 threads gives bit-identical parameters (fp32 and bf16). bf16 rows are skipped on a
// kernel table without bf16.
//
//   bench_resnet --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
// HANDS_BENCH_BATCH=<n> changes the batch (default 256).
//
// FLOPs per step: 2 per multiply-add, forward through every convolution, backward = weight
// gradient + input gradient (none for conv1, whose input is the image), plus the Linear layers
// (3x their forward). BatchNorm, pooling, ReLU and Adam are not counted (memory-bound).
#include <benchmark/benchmark.h>
#include <tbb/parallel_for.h>

#include <time.h>

#include <algorithm>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/kernels/resnet_kernels.hpp"
#include "learn/nn/resnet.hpp"

namespace {

namespace kn = hands::kernels;
using hands::learn::ResNetPolicy;
using hands::learn::ResNetPolicyConfig;

int bench_batch() {
  const char* env = std::getenv("HANDS_BENCH_BATCH");
  return env && *env ? std::atoi(env) : 256;
}

double cpu_seconds(clockid_t id) {
  timespec ts{};
  clock_gettime(id, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// The FMA peak microkernel of the process's ISA on `threads` oneTBB workers: GFLOP/s of wall
// time, and GFLOP per CPU-second of the threads that ran it (per core: what one core delivers
// while it runs us, which holds on a machine shared with other jobs).
struct Peak {
  double wall, per_cpu;
};
Peak peak_gflops(int threads, bool bf16 = false) {
  const auto& k = kn::table();
  double (*peak)(int64_t) = bf16 ? k.bf16_peak : k.fma_peak;
  std::vector<double> flops(static_cast<size_t>(threads)), cpu(static_cast<size_t>(threads));
  hands::Stopwatch w;
  tbb::parallel_for(0, threads, [&](int t) {
    const double c0 = cpu_seconds(CLOCK_THREAD_CPUTIME_ID);
    flops[static_cast<size_t>(t)] = peak(bf16 ? 10'000'000 : 20'000'000);
    cpu[static_cast<size_t>(t)] = cpu_seconds(CLOCK_THREAD_CPUTIME_ID) - c0;
  }, tbb::simple_partitioner());
  const double s = w.seconds();
  double total = 0, total_cpu = 0;
  for (size_t t = 0; t < flops.size(); ++t) {
    total += flops[t];
    total_cpu += cpu[t];
  }
  return {total / s * 1e-9, total / total_cpu * 1e-9};
}

struct Inputs {
  std::vector<uint8_t> obs;
  std::vector<float> proprio, actions;
};

Inputs make_inputs(const ResNetPolicyConfig& c, int batch) {
  Inputs in;
  hands::Rng rng(7, 7);
  in.obs.resize(static_cast<size_t>(batch) * c.height * c.width * 3);
  for (auto& v : in.obs) v = static_cast<uint8_t>(rng.below(256));
  in.proprio.resize(static_cast<size_t>(batch) * c.proprio_dim);
  for (auto& v : in.proprio) v = rng.uniform();
  in.actions.resize(static_cast<size_t>(batch) * c.action_dim);
  for (auto& v : in.actions) v = 2 * rng.uniform() - 1;
  return in;
}

double step_flops(const ResNetPolicy& net, int batch) {
  const ResNetPolicyConfig& c = net.config();
  double lin = 8.0 * c.base_width * c.feature_dim;
  int in = c.proprio_dim + c.feature_dim;
  for (int h : c.hidden) {
    lin += double(in) * h;
    in = h;
  }
  lin += double(in) * c.action_dim;
  return batch * (2.0 * 3.0 * net.conv_macs() - 2.0 * net.conv1_macs() + 2.0 * 3.0 * lin);
}

void train_step(ResNetPolicy& net, ResNetPolicy::Acts& acts, const Inputs& in, int batch) {
  net.params().zero_grad();
  net.forward(acts, in.obs.data(), in.proprio.data(), batch, true);
  net.backward(acts, in.actions.data());
  net.params().adam_step(kn::AdamConfig{.lr = 1e-3});
}

bool skip_without_bf16(benchmark::State& state, bool bf16) {
  if (bf16 && !kn::bf16_supported(kn::table())) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return true;
  }
  return false;
}

ResNetPolicyConfig config(bool bf16) {
  ResNetPolicyConfig cfg;
  cfg.precision = bf16 ? kn::Precision::bf16 : kn::Precision::fp32;
  return cfg;
}

void BM_ResNetStep(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  const bool bf16 = state.range(1) != 0;
  if (skip_without_bf16(state, bf16)) return;
  hands::ThreadLimit limit(threads);
  const int batch = bench_batch();
  const ResNetPolicyConfig cfg = config(bf16);
  ResNetPolicy net(cfg);
  ResNetPolicy::Acts acts(net, batch);
  const Inputs in = make_inputs(cfg, batch);
  train_step(net, acts, in, batch);  // warm-up: page in the activations and workspaces
  const Peak peak = peak_gflops(threads, bf16);
  int64_t steps = 0;
  const double cpu0 = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID);
  for (auto _ : state) {
    train_step(net, acts, in, batch);
    ++steps;
  }
  const double cpu = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID) - cpu0;
  const double flops = step_flops(net, batch);
  using benchmark::Counter;
  state.SetLabel(std::string("resnet18 84x84 ") + kn::isa_name(kn::table().isa) + " " +
                 kn::precision_name(cfg.precision));
  state.counters["samples_per_s"] = Counter(double(steps) * batch, Counter::kIsRate);
  state.counters["GFLOPS"] = Counter(double(steps) * flops * 1e-9, Counter::kIsRate);
  state.counters["peak_GFLOPS"] = peak.wall;
  state.counters["GFLOP_per_step"] = flops * 1e-9;
  state.counters["bound_samples_per_s"] = peak.wall / (flops * 1e-9) * batch;
  // The same ratio per CPU-second: step GFLOP per process CPU-second (oneTBB's idle spinning
  // included) over the peak's GFLOP per CPU-second.
  state.counters["cpu_pct_of_bound"] = double(steps) * flops * 1e-9 / cpu / peak.per_cpu * 100.0;
}
BENCHMARK(BM_ResNetStep)->ArgsProduct({{1, 2}, {0, 1}})->ArgNames({"threads", "bf16"})
    ->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

// fp32 and bf16 training steps alternating in one process (2 threads), the order swapped every
// iteration, so both see the same machine load: bf16_over_fp32 = median of the per-iteration
// speed ratios.
void BM_ResNetPrecision(benchmark::State& state) {
  if (skip_without_bf16(state, true)) return;
  hands::ThreadLimit limit(2);
  const int batch = bench_batch();
  ResNetPolicy n32(config(false)), n16(config(true));
  ResNetPolicy::Acts a32(n32, batch), a16(n16, batch);
  const Inputs in = make_inputs(n32.config(), batch);
  auto run = [&](bool bf16) {
    hands::Stopwatch w;
    if (bf16) {
      train_step(n16, a16, in, batch);
    } else {
      train_step(n32, a32, in, batch);
    }
    return w.seconds();
  };
  run(false);  // warm-up
  run(true);
  double t32 = 0, t16 = 0;
  int64_t n = 0;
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
    ++n;
  }
  std::sort(ratio.begin(), ratio.end());
  state.SetLabel(std::string("resnet18 84x84 ") + kn::isa_name(kn::table().isa));
  state.counters["fp32_samples_per_s"] = double(n) * batch / t32;
  state.counters["bf16_samples_per_s"] = double(n) * batch / t16;
  state.counters["bf16_over_fp32"] = ratio.empty() ? 0.0 : ratio[ratio.size() / 2];
}
BENCHMARK(BM_ResNetPrecision)->Iterations(8)->Unit(benchmark::kSecond)->UseRealTime();

// One distinct convolution of ResNet-18 at 84 x 84 (index into the list below): op 0 forward,
// 1 input gradient, 2 weight gradient; 2 threads.
struct ConvShape {
  const char* name;
  int ih, cin, cout, k, stride, pad;
};
const ConvShape kShapes[] = {
    {"conv1 7x7/2 3->64 @84", 84, 3, 64, 7, 2, 3},       {"l1 3x3/1 64->64 @21", 21, 64, 64, 3, 1, 1},
    {"l2 3x3/2 64->128 @21", 21, 64, 128, 3, 2, 1},      {"l2 3x3/1 128->128 @11", 11, 128, 128, 3, 1, 1},
    {"l2 down 1x1/2 64->128 @21", 21, 64, 128, 1, 2, 0}, {"l3 3x3/2 128->256 @11", 11, 128, 256, 3, 2, 1},
    {"l3 3x3/1 256->256 @6", 6, 256, 256, 3, 1, 1},      {"l4 3x3/2 256->512 @6", 6, 256, 512, 3, 2, 1},
    {"l4 3x3/1 512->512 @3", 3, 512, 512, 3, 1, 1},
};

void BM_ResNetConv(benchmark::State& state) {
  const ConvShape& s = kShapes[state.range(0)];
  const int op = static_cast<int>(state.range(1));
  const bool bf16 = state.range(2) != 0;
  if (skip_without_bf16(state, bf16)) return;
  const kn::Precision p = bf16 ? kn::Precision::bf16 : kn::Precision::fp32;
  hands::ThreadLimit limit(2);
  const int batch = bench_batch();
  const kn::ConvDims d = kn::make_conv_dims(s.ih, s.ih, s.cin, s.cout, s.k, s.stride, s.pad);
  std::vector<float> x(static_cast<size_t>(batch) * s.ih * s.ih * s.cin, 0.5f);
  std::vector<float> w(static_cast<size_t>(s.k) * s.k * s.cin * s.cout, 0.01f);
  std::vector<float> y(static_cast<size_t>(batch) * d.oh * d.ow * s.cout, 0.1f);
  std::vector<float> dw(w.size(), 0.0f);
  kn::ResConvWorkspace ws;
  auto run = [&] {
    const kn::Table& k = kn::table();
    if (op == 0) kn::conv_forward(y.data(), x.data(), w.data(), d, batch, ws, k, p);
    if (op == 1) kn::conv_backward_input(x.data(), y.data(), w.data(), d, batch, ws, k, p);
    if (op == 2) kn::conv_backward_weight(dw.data(), x.data(), y.data(), d, batch, ws, k, p);
  };
  run();
  const Peak peak = peak_gflops(2, bf16);
  int64_t n = 0;
  const double cpu0 = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID);
  for (auto _ : state) {
    run();
    ++n;
  }
  const double cpu = cpu_seconds(CLOCK_PROCESS_CPUTIME_ID) - cpu0;
  const double flops = 2.0 * batch * d.oh * d.ow * double(s.cout) * s.k * s.k * s.cin;
  const char* ops[] = {"forward", "input grad", "weight grad"};
  state.SetLabel(std::string(s.name) + " " + ops[op] + " " + kn::precision_name(p));
  using benchmark::Counter;
  state.counters["GFLOPS"] = Counter(double(n) * flops * 1e-9, Counter::kIsRate);
  state.counters["pct_of_peak"] = Counter(double(n) * flops * 1e-9 / peak.wall * 100.0, Counter::kIsRate);
  state.counters["cpu_pct_of_peak"] = double(n) * flops * 1e-9 / cpu / peak.per_cpu * 100.0;
}
void conv_args(benchmark::internal::Benchmark* b) {
  for (int s = 0; s < 9; ++s)
    for (int op = 0; op < 3; ++op)
      for (int bf16 = 0; bf16 < 2; ++bf16)
        if (s != 0 || op != 1) b->Args({s, op, bf16});  // conv1 has no input gradient in the network
}
BENCHMARK(BM_ResNetConv)->Apply(conv_args)->Unit(benchmark::kMillisecond)->UseRealTime();

// A full-size step on 1 thread and on 2 threads from the same init: 1 if the parameters, the
// running statistics and the mean are bit-identical.
void BM_ResNetDeterminism(benchmark::State& state) {
  const bool bf16 = state.range(0) != 0;
  if (skip_without_bf16(state, bf16)) return;
  const int batch = bench_batch();
  const ResNetPolicyConfig cfg = config(bf16);
  const Inputs in = make_inputs(cfg, batch);
  double same = 0;
  for (auto _ : state) {
    std::vector<float> out[2];
    for (int t = 0; t < 2; ++t) {
      hands::ThreadLimit limit(t + 1);
      ResNetPolicy net(cfg);
      ResNetPolicy::Acts acts(net, batch);
      train_step(net, acts, in, batch);
      out[t].assign(net.params().params(), net.params().params() + net.params().size());
      out[t].insert(out[t].end(), net.running().begin(), net.running().end());
      out[t].insert(out[t].end(), acts.mu.begin(), acts.mu.end());
    }
    same = out[0] == out[1] ? 1.0 : 0.0;
  }
  state.counters["bitwise_equal"] = same;
}
BENCHMARK(BM_ResNetDeterminism)->Arg(0)->Arg(1)->ArgName("bf16")->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
