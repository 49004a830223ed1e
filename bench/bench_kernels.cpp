// Learner kernel benchmarks: the fp32 FMA peak of each ISA and the bf16 dot-product peak
// (VDPBF16PS; TDPBF16PS where AMX runs), 1 and 2 threads, and in the same run GFLOP/s and % of
// the peak of the precision used for the convolutions at the DrQ-v2 shapes, the trunk Linear and
// a whole encoder forward + backward, each in fp32 (precision:0) and bf16 (precision:1); and
// direct vs Winograd F(2x2) / F(4x4) on conv2-4, interleaved in one benchmark, in fp32 and in
// bf16 (forward and input gradient; BM_ConvAlgos).
//
//   bench_kernels --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//                 --benchmark_out=kernels.json --benchmark_out_format=json
//
// HANDS_BENCH_BATCH (default 256) sets the batch; HANDS_KERNELS picks the kernel set measured
// (the peak is always measured for that same set). Counters: GFLOPS, peak_GFLOPS, pct_peak (each
// kernel call is paired with a peak slice of the same ISA, precision and thread count: FMA for
// fp32, bf16 dot products for bf16; see timed()). bf16 runs on a table without bf16 are skipped.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <initializer_list>
#include <cstdlib>
#include <string>
#include <vector>

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/nn/layers.hpp"

namespace {

namespace kn = hands::kernels;
using Clock = std::chrono::steady_clock;

int bench_batch() {
  const char* env = std::getenv("HANDS_BENCH_BATCH");
  return env && *env ? std::atoi(env) : 256;
}

// Runs the fp32 FMA peak (or the bf16 one) as `threads` oneTBB tasks (under the caller's
// ThreadLimit, on the same worker threads the kernels use); returns GFLOP/s.
double measure_peak(const kn::Table& k, int threads, int64_t iters, bool bf16 = false) {
  std::vector<double> flops(static_cast<size_t>(threads));
  double (*peak)(int64_t) = bf16 ? k.bf16_peak : k.fma_peak;
  const auto t0 = Clock::now();
  tbb::parallel_for(0, threads, [&](int t) { flops[static_cast<size_t>(t)] = peak(iters); },
                    tbb::simple_partitioner());
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  double total = 0.0;
  for (double f : flops) total += f;
  return total / s * 1e-9;
}

// Limits oneTBB to n threads. hands::ThreadLimit alone does not take effect at the time of
// writing (see the report of issue 4), so a tbb::global_control owned here backs it up.
class Threads {
 public:
  explicit Threads(int n)
      : limit_(n), control_(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(n)) {}

 private:
  hands::ThreadLimit limit_;
  tbb::global_control control_;
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0.0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

kn::Precision precision_arg(const benchmark::State& state, int index) {
  return state.range(index) ? kn::Precision::bf16 : kn::Precision::fp32;
}

// Times `body` per iteration (manual time) and reports, for `flops` per call:
//   GFLOPS        median over iterations of the kernel's rate;
//   peak_GFLOPS   median of a peak slice (same ISA, same threads; the FMA peak for fp32, the
//                 bf16 dot-product peak for bf16) run just before each call;
//   pct_peak      median over iterations of kernel rate / the peak slice next to it.
// Pairing each call with its own peak slice makes pct_peak robust to other load on a shared
// machine, which moves both together.
template <class Body>
void timed(benchmark::State& state, double flops, int threads, kn::Precision prec, Body body) {
  const kn::Table& k = kn::table();
  const bool bf16 = prec == kn::Precision::bf16;
  if (bf16 && !kn::bf16_supported(k)) {
    state.SkipWithError("the kernel table has no bf16 entries");
    return;
  }
  Threads limit(threads);
  body();  // warm-up: first-touch of buffers and per-thread scratch
  std::vector<double> rate, peak, ratio;
  for (auto _ : state) {
    const double p = measure_peak(k, threads, bf16 ? 2'000'000 : 4'000'000, bf16);
    const auto t0 = Clock::now();
    body();
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    state.SetIterationTime(s);
    rate.push_back(flops / s * 1e-9);
    peak.push_back(p);
    ratio.push_back(rate.back() / p);
  }
  state.counters["GFLOPS"] = median(rate);
  state.counters["peak_GFLOPS"] = median(peak);
  state.counters["pct_peak"] = 100.0 * median(ratio);
  state.SetLabel(std::string(k.name) + " " + kn::precision_name(prec) +
                 " threads=" + std::to_string(threads) + " batch=" + std::to_string(bench_batch()));
}

// One ISA's peak on 1 or 2 threads, the median of the iterations: fp32 FMA with independent
// chains (24 zmm / 12 ymm) so both FMA pipes of a core stay busy, or bf16 with 24 independent
// VDPBF16PS chains (avx512bf16: 64 flops each) or 4 accumulator tiles of TDPBF16PS (amx:
// 16 x 16 x 32 x 2 flops each).
void run_peak(benchmark::State& state, bool bf16) {
  const auto isa = static_cast<kn::Isa>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  if (!kn::isa_supported(isa)) {
    state.SkipWithError("ISA not supported on this CPU");
    return;
  }
  const kn::Table& k = kn::table_for(isa);
  Threads limit(threads);
  const int64_t iters = !bf16 ? 10'000'000 : isa == kn::Isa::amx ? 1'000'000 : 5'000'000;
  std::vector<double> rate;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    rate.push_back(measure_peak(k, threads, iters, bf16));
    state.SetIterationTime(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  state.counters["GFLOPS"] = median(rate);
  state.SetLabel(std::string(kn::isa_name(isa)) + " threads=" + std::to_string(threads));
}

// (isa, threads) rows for the ISAs of `want` this CPU runs, so a peak it cannot measure is not
// listed as an error; a CPU with none of them keeps the first ISA's rows, which say so.
void isa_rows(benchmark::internal::Benchmark* b, std::initializer_list<kn::Isa> want) {
  std::vector<kn::Isa> isas;
  for (kn::Isa isa : want) {
    if (kn::isa_supported(isa)) isas.push_back(isa);
  }
  if (isas.empty()) isas.push_back(*want.begin());
  for (kn::Isa isa : isas) {
    for (int threads : {1, 2}) b->Args({static_cast<int>(isa), threads});
  }
}

void BM_FmaPeak(benchmark::State& state) { run_peak(state, false); }
BENCHMARK(BM_FmaPeak)
    ->Apply([](benchmark::internal::Benchmark* b) { isa_rows(b, {kn::Isa::avx2, kn::Isa::avx512}); })
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(5);

void BM_Bf16Peak(benchmark::State& state) { run_peak(state, true); }
BENCHMARK(BM_Bf16Peak)
    ->Apply([](benchmark::internal::Benchmark* b) { isa_rows(b, {kn::Isa::avx512bf16, kn::Isa::amx}); })
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(5);

std::vector<float> random_vec(size_t n, uint64_t stream, float scale) {
  hands::Rng rng(7, stream);
  std::vector<float> v(n);
  for (float& x : v) x = scale * (2.0f * rng.uniform() - 1.0f);
  return v;
}

// The DrQ-v2 encoder's four convolutions: 9x84x84 -> 32x41x41 -> 39 -> 37 -> 35.
kn::Conv3x3Dims layer_dims(int layer) {
  static const int in[] = {84, 41, 39, 37};
  return kn::make_conv3x3_dims(in[layer], in[layer], layer == 0 ? 9 : 32, 32, layer == 0 ? 2 : 1);
}

double conv_flops(const kn::Conv3x3Dims& d, int batch) {
  return 2.0 * batch * d.oh * d.ow * d.cout * 9.0 * d.cin;
}

struct ConvData {
  kn::Conv3x3Dims d;
  int batch;
  std::vector<float> in, w, b, out, dout, din, dw, db;
  std::vector<uint8_t> in8;
  kn::ConvWorkspace ws;
  ConvData(int layer, int batch_)
      : d(layer_dims(layer)), batch(batch_), ws(layer_dims(layer), batch_) {
    const size_t ni = static_cast<size_t>(batch) * d.ih * d.iw * d.cin;
    const size_t no = static_cast<size_t>(batch) * d.oh * d.ow * d.cout;
    in = random_vec(ni, 1, 1.0f);
    in8.resize(ni);
    for (size_t i = 0; i < ni; ++i) in8[i] = static_cast<uint8_t>(i * 2654435761u >> 24);
    w = random_vec(static_cast<size_t>(9) * d.cin * d.cout, 2, 0.1f);
    b = random_vec(static_cast<size_t>(d.cout), 3, 0.1f);
    out.resize(no);
    dout = random_vec(no, 4, 1.0f);
    din.resize(ni);
    dw.assign(w.size(), 0.0f);
    db.assign(b.size(), 0.0f);
  }
};

void BM_ConvForward(benchmark::State& state) {
  const int layer = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  const kn::Precision p = precision_arg(state, 2);
  const kn::Table& k = kn::table();
  ConvData x(layer, bench_batch());
  timed(state, conv_flops(x.d, x.batch), threads, p, [&] {
    if (layer == 0) {
      kn::conv3x3_forward_u8(x.out.data(), x.in8.data(), x.w.data(), x.b.data(), x.d, x.batch, true,
                             k, p);
    } else {
      kn::conv3x3_forward(x.out.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true, k,
                          p);
    }
  });
}

void BM_ConvBackwardInput(benchmark::State& state) {
  const int layer = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  const kn::Precision p = precision_arg(state, 2);
  ConvData x(layer, bench_batch());
  timed(state, conv_flops(x.d, x.batch), threads, p, [&] {
    kn::conv3x3_backward_input(x.din.data(), x.dout.data(), x.w.data(), x.d, x.batch, x.ws,
                               kn::table(), p);
  });
}

void BM_ConvBackwardWeight(benchmark::State& state) {
  const int layer = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  const kn::Precision p = precision_arg(state, 2);
  const kn::Table& k = kn::table();
  ConvData x(layer, bench_batch());
  timed(state, conv_flops(x.d, x.batch), threads, p, [&] {
    if (layer == 0) {
      kn::conv3x3_backward_weight_u8(x.dw.data(), x.db.data(), x.in8.data(), x.dout.data(), x.d,
                                     x.batch, x.ws, k, p);
    } else {
      kn::conv3x3_backward_weight(x.dw.data(), x.db.data(), x.in.data(), x.dout.data(), x.d,
                                  x.batch, x.ws, k, p);
    }
  });
}

BENCHMARK(BM_ConvForward)
    ->ArgNames({"layer", "threads", "bf16"})
    ->ArgsProduct({{0, 1, 2, 3}, {1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ConvBackwardInput)
    ->ArgNames({"layer", "threads", "bf16"})
    ->ArgsProduct({{1, 2, 3}, {1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ConvBackwardWeight)
    ->ArgNames({"layer", "threads", "bf16"})
    ->ArgsProduct({{0, 1, 2, 3}, {1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// Direct vs Winograd F(2x2) vs F(4x4) on conv2-4 (fp32), interleaved: every iteration runs the
// three algorithms back to back (after one FMA-peak slice), so their ratios see the same load.
// op 0 forward (+bias, ReLU), 1 input gradient, 2 weight gradient (+bias gradient). Counters per
// algorithm (direct, wino2, wino4): <algo>_ms (median), <algo>_GFLOPS = the direct convolution's
// FLOP count / time ("effective" for Winograd, which executes fewer), <algo>_pct_peak against
// the FMA peak slice of the same iteration; speedup_wino2 / speedup_wino4 = median over
// iterations of direct time / Winograd time.
void BM_ConvAlgos(benchmark::State& state) {
  const int layer = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  const int op = static_cast<int>(state.range(2));
  const bool bf16 = state.range(3) != 0;
  const kn::Table& k = kn::table();
  if (bf16 && !kn::bf16_supported(k)) {
    state.SkipWithError("no bf16 kernels in this table");
    return;
  }
  if (bf16 && op == 2) {
    state.SkipWithError("the bf16 weight gradient always runs direct");
    return;
  }
  const kn::Precision prec = bf16 ? kn::Precision::bf16 : kn::Precision::fp32;
  ConvData x(layer, bench_batch());
  const kn::ConvAlgo algos[3] = {kn::ConvAlgo::direct, kn::ConvAlgo::winograd2,
                                 kn::ConvAlgo::winograd4};
  const char* names[3] = {"direct", "wino2", "wino4"};
  auto run = [&](kn::ConvAlgo a) {
    if (op == 0) {
      kn::conv3x3_forward(x.out.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true, k,
                          prec, a);
    } else if (op == 1) {
      kn::conv3x3_backward_input(x.din.data(), x.dout.data(), x.w.data(), x.d, x.batch, x.ws, k,
                                 prec, a);
    } else {
      kn::conv3x3_backward_weight(x.dw.data(), x.db.data(), x.in.data(), x.dout.data(), x.d,
                                  x.batch, x.ws, k, prec, a);
    }
  };
  Threads limit(threads);
  for (kn::ConvAlgo a : algos) run(a);  // warm-up
  const double flops = conv_flops(x.d, x.batch);
  std::vector<double> ms[3], pct[3], sp2, sp4;
  for (auto _ : state) {
    const double p = measure_peak(k, threads, 4'000'000, bf16);
    double t[3];
    for (int i = 0; i < 3; ++i) {
      const auto t0 = Clock::now();
      run(algos[i]);
      t[i] = std::chrono::duration<double>(Clock::now() - t0).count();
      ms[i].push_back(1e3 * t[i]);
      pct[i].push_back(100.0 * flops / t[i] * 1e-9 / p);
    }
    state.SetIterationTime(t[0] + t[1] + t[2]);
    sp2.push_back(t[0] / t[1]);
    sp4.push_back(t[0] / t[2]);
  }
  for (int i = 0; i < 3; ++i) {
    const std::string n = names[i];
    state.counters[n + "_ms"] = median(ms[i]);
    state.counters[n + "_GFLOPS"] = flops / (median(ms[i]) * 1e-3) * 1e-9;
    state.counters[n + "_pct_peak"] = median(pct[i]);
  }
  state.counters["speedup_wino2"] = median(sp2);
  state.counters["speedup_wino4"] = median(sp4);
  static const char* ops[3] = {"forward", "input-grad", "weight-grad"};
  state.SetLabel(std::string(k.name) + " conv" + std::to_string(layer + 1) + " " + ops[op] +
                 " " + kn::precision_name(prec) + " threads=" + std::to_string(threads) + " batch=" + std::to_string(bench_batch()));
}
BENCHMARK(BM_ConvAlgos)
    ->ArgNames({"layer", "threads", "op", "bf16"})
    ->ArgsProduct({{1, 2, 3}, {1, 2}, {0, 1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(7);

// The trunk's Linear 39200 -> 50: forward, and backward (input + weight gradients).
struct TrunkData {
  int batch, k = 39200, n = 50;
  std::vector<float> x, w, b, y, dy, dx, dw, db;
  explicit TrunkData(int batch_) : batch(batch_) {
    x = random_vec(static_cast<size_t>(batch) * k, 1, 1.0f);
    w = random_vec(static_cast<size_t>(n) * k, 2, 0.01f);
    b = random_vec(static_cast<size_t>(n), 3, 0.1f);
    y.resize(static_cast<size_t>(batch) * n);
    dy = random_vec(y.size(), 4, 1.0f);
    dx.resize(x.size());
    dw.assign(w.size(), 0.0f);
    db.assign(b.size(), 0.0f);
  }
};

void BM_TrunkLinearForward(benchmark::State& state) {
  TrunkData t(bench_batch());
  const kn::Precision p = precision_arg(state, 1);
  timed(state, 2.0 * t.batch * t.k * t.n, static_cast<int>(state.range(0)), p, [&] {
    kn::linear_forward(t.y.data(), t.x.data(), t.w.data(), t.b.data(), t.batch, t.k, t.n,
                       kn::table(), p);
  });
}

void BM_TrunkLinearBackward(benchmark::State& state) {
  TrunkData t(bench_batch());
  const kn::Precision p = precision_arg(state, 1);
  timed(state, 4.0 * t.batch * t.k * t.n, static_cast<int>(state.range(0)), p, [&] {
    kn::linear_backward(t.dx.data(), t.dw.data(), t.db.data(), t.dy.data(), t.x.data(), t.w.data(),
                        t.batch, t.k, t.n, kn::table(), p);
  });
}

// The critic / actor hidden Linear 1024 -> 1024, forward + backward (dx and dw).
void BM_HiddenLinear(benchmark::State& state) {
  const int batch = bench_batch(), k = 1024, n = 1024;
  const kn::Precision p = precision_arg(state, 1);
  const auto x = random_vec(static_cast<size_t>(batch) * k, 1, 1.0f);
  const auto w = random_vec(static_cast<size_t>(n) * k, 2, 0.03f);
  const auto b = random_vec(static_cast<size_t>(n), 3, 0.1f);
  const auto dy = random_vec(static_cast<size_t>(batch) * n, 4, 1.0f);
  std::vector<float> y(dy.size()), dx(x.size()), dw(w.size()), db(b.size());
  timed(state, 6.0 * batch * k * n, static_cast<int>(state.range(0)), p, [&] {
    kn::linear_forward(y.data(), x.data(), w.data(), b.data(), batch, k, n, kn::table(), p);
    kn::linear_backward(dx.data(), dw.data(), db.data(), dy.data(), x.data(), w.data(), batch, k, n,
                        kn::table(), p);
  });
}
BENCHMARK(BM_TrunkLinearForward)
    ->ArgNames({"threads", "bf16"})
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TrunkLinearBackward)
    ->ArgNames({"threads", "bf16"})
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_HiddenLinear)
    ->ArgNames({"threads", "bf16"})
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

// A whole encoder forward + backward (weight gradients of all four convs, input gradients of
// convs 2-4, ReLU masks), as one critic update does per camera on obs.
void BM_EncoderForwardBackward(benchmark::State& state) {
  const int batch = bench_batch(), threads = static_cast<int>(state.range(0));
  const kn::Precision p = precision_arg(state, 1);
  hands::learn::ParamStore ps;
  hands::learn::Encoder::Config cfg;
  cfg.precision = p;
  const hands::learn::Encoder enc(ps, cfg);
  ps.finalize();
  enc.init(ps, 1, 0);
  hands::learn::Encoder::Acts acts(enc, batch);
  std::vector<uint8_t> obs(static_cast<size_t>(batch) * 84 * 84 * 9);
  for (size_t i = 0; i < obs.size(); ++i) obs[i] = static_cast<uint8_t>(i * 2654435761u >> 24);
  const auto dout = random_vec(static_cast<size_t>(batch) * enc.out_dim(), 5, 1e-3f);
  double flops = 0.0;
  for (int l = 0; l < 4; ++l) flops += conv_flops(layer_dims(l), batch) * (l == 0 ? 2.0 : 3.0);
  timed(state, flops, threads, p, [&] {
    enc.forward(ps, acts, obs.data(), batch);
    enc.backward(ps, acts, dout.data());
  });
}
BENCHMARK(BM_EncoderForwardBackward)
    ->ArgNames({"threads", "bf16"})
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::AddCustomContext("kernels", kn::table().name);
  benchmark::AddCustomContext("batch", std::to_string(bench_batch()));
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
