// The ResNet kernels (learn/kernels/resnet_kernels.hpp): every table (reference, AVX2, AVX-512)
// against a float64 oracle written here from the definitions, on the ResNet-18 layer kinds with
// ragged sizes and channel counts; finite-difference checks of every layer's backward;
// bit-identical results for 1 and 2 threads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "learn/kernels/resnet_kernels.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::kernels {
namespace {

using test::random_u8;
using test::random_vec;

std::vector<Isa> all_isas() {
  std::vector<Isa> v{Isa::reference};
  for (Isa i : test::simd_isas()) v.push_back(i);
  return v;
}

// Double oracles over the unpadded channels-last tensors.
double in_at(const std::vector<float>& x, const ConvDims& d, int b, int y, int xx, int c) {
  if (y < 0 || y >= d.ih || xx < 0 || xx >= d.iw) return 0.0;
  return x[((static_cast<size_t>(b) * d.ih + y) * d.iw + xx) * d.cin + c];
}

std::vector<double> oracle_fwd(const std::vector<float>& x, const std::vector<float>& w,
                               const ConvDims& d, int batch) {
  std::vector<double> out(static_cast<size_t>(batch) * d.oh * d.ow * d.cout, 0.0);
  for (int b = 0; b < batch; ++b)
    for (int oy = 0; oy < d.oh; ++oy)
      for (int ox = 0; ox < d.ow; ++ox)
        for (int co = 0; co < d.cout; ++co) {
          double s = 0.0;
          for (int ky = 0; ky < d.k; ++ky)
            for (int kx = 0; kx < d.k; ++kx)
              for (int ci = 0; ci < d.cin; ++ci)
                s += in_at(x, d, b, oy * d.stride - d.pad + ky, ox * d.stride - d.pad + kx, ci) *
                     w[((static_cast<size_t>(ky) * d.k + kx) * d.cin + ci) * d.cout + co];
          out[((static_cast<size_t>(b) * d.oh + oy) * d.ow + ox) * d.cout + co] = s;
        }
  return out;
}

// din and dw of L = sum(g * out).
void oracle_bwd(std::vector<double>& din, std::vector<double>& dw, const std::vector<float>& x,
                const std::vector<float>& w, const std::vector<float>& g, const ConvDims& d,
                int batch) {
  din.assign(x.size(), 0.0);
  dw.assign(w.size(), 0.0);
  for (int b = 0; b < batch; ++b)
    for (int oy = 0; oy < d.oh; ++oy)
      for (int ox = 0; ox < d.ow; ++ox)
        for (int co = 0; co < d.cout; ++co) {
          const double gv = g[((static_cast<size_t>(b) * d.oh + oy) * d.ow + ox) * d.cout + co];
          for (int ky = 0; ky < d.k; ++ky)
            for (int kx = 0; kx < d.k; ++kx) {
              const int iy = oy * d.stride - d.pad + ky, ix = ox * d.stride - d.pad + kx;
              if (iy < 0 || iy >= d.ih || ix < 0 || ix >= d.iw) continue;
              for (int ci = 0; ci < d.cin; ++ci) {
                const size_t wi = ((static_cast<size_t>(ky) * d.k + kx) * d.cin + ci) * d.cout + co;
                const size_t xi = ((static_cast<size_t>(b) * d.ih + iy) * d.iw + ix) * d.cin + ci;
                din[xi] += gv * w[wi];
                dw[wi] += gv * x[xi];
              }
            }
        }
}

// Max |got - want| over max |want| (NaN fails).
double rel(const std::vector<float>& got, const std::vector<double>& want) {
  double e = 0.0, m = 0.0;
  for (size_t i = 0; i < want.size(); ++i) {
    const double d = std::fabs(got[i] - want[i]);
    if (!(d <= e)) e = d;
    m = std::max(m, std::fabs(want[i]));
  }
  return e / (m + 1e-30);
}

struct Case {
  int ih, iw, cin, cout, k, stride, pad, batch;
};

// The ResNet-18 kinds (7x7/2 pad 3, 3x3/1 pad 1, 3x3/2 pad 1, 1x1/2 pad 0) with ragged sizes and
// channel counts that exercise full and masked channel vectors and ragged pixel tiles, and the
// full-width shapes of stage 1 and stage 4 at batch 2.
const Case kCases[] = {
    {13, 11, 3, 19, 7, 2, 3, 3},  {9, 7, 5, 70, 3, 1, 1, 2},   {10, 9, 67, 33, 3, 2, 1, 2},
    {7, 8, 21, 131, 1, 2, 0, 3},  {3, 3, 130, 64, 3, 1, 1, 5}, {21, 21, 64, 64, 3, 1, 1, 2},
    {6, 6, 256, 512, 3, 2, 1, 2}, {5, 4, 17, 16, 3, 1, 1, 1},
};

TEST(ResConv, DimsAndErrors) {
  const ConvDims d = make_conv_dims(84, 84, 3, 64, 7, 2, 3);
  EXPECT_EQ(d.oh, 42);
  EXPECT_EQ(d.ow, 42);
  EXPECT_EQ(make_conv_dims(21, 21, 64, 128, 3, 2, 1).oh, 11);
  EXPECT_EQ(make_conv_dims(21, 21, 64, 128, 1, 2, 0).oh, 11);
  EXPECT_EQ(make_conv_dims(3, 3, 512, 512, 3, 1, 1).oh, 3);
  EXPECT_THROW(make_conv_dims(4, 4, 3, 8, 3, 0, 1), Error);
  EXPECT_THROW(make_conv_dims(4, 4, 3, 8, 3, 1, 3), Error);
  EXPECT_THROW(make_conv_dims(1, 1, 3, 8, 5, 1, 1), Error);
  EXPECT_THROW(make_conv_dims(4, 4, 0, 8, 3, 1, 1), Error);
  ConvDims bad = d;
  bad.oh = 41;
  std::vector<float> x(84 * 84 * 3), w(49 * 3 * 64), y(42 * 42 * 64);
  ResConvWorkspace ws;
  EXPECT_THROW(conv_forward(y.data(), x.data(), w.data(), bad, 1, ws), Error);
  EXPECT_THROW(conv_forward(y.data(), x.data(), w.data(), d, 0, ws), Error);
}

TEST(ResConv, EveryTableMatchesTheOracle) {
  for (const Case& c : kCases) {
    const ConvDims d = make_conv_dims(c.ih, c.iw, c.cin, c.cout, c.k, c.stride, c.pad);
    char label[96];
    std::snprintf(label, sizeof label, "%dx%d/%d pad %d, %dx%dx%d -> %d", c.k, c.k, c.stride, c.pad,
                  c.ih, c.iw, c.cin, c.cout);
    SCOPED_TRACE(label);
    const auto x = random_vec(static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin, 1);
    const auto w = random_vec(static_cast<size_t>(c.k) * c.k * c.cin * c.cout, 2);
    const auto g = random_vec(static_cast<size_t>(c.batch) * d.oh * d.ow * c.cout, 3);
    const std::vector<double> want = oracle_fwd(x, w, d, c.batch);
    std::vector<double> din_want, dw_want;
    oracle_bwd(din_want, dw_want, x, w, g, d, c.batch);
    for (Isa isa : all_isas()) {
      SCOPED_TRACE(isa_name(isa));
      const Table& k = table_for(isa);
      ResConvWorkspace ws;
      std::vector<float> y(want.size(), std::nanf("")), din(x.size(), std::nanf(""));
      std::vector<float> dw(w.size(), 0.0f);
      conv_forward(y.data(), x.data(), w.data(), d, c.batch, ws, k);
      conv_backward_input(din.data(), g.data(), w.data(), d, c.batch, ws, k);
      conv_backward_weight(dw.data(), x.data(), g.data(), d, c.batch, ws, k);
      // fp32 sums of K K Cin (forward), K K Cout (input) or B OH OW (weight) terms of size ~1:
      // a few ulps of the largest partial sums; 1e-5 of the tensor's max leaves room for the
      // longest reduction here (4608 terms) and catches any indexing error (O(1)).
      EXPECT_LT(rel(y, want), 1e-5);
      EXPECT_LT(rel(din, din_want), 1e-5);
      EXPECT_LT(rel(dw, dw_want), 1e-5);
      // The weight gradient accumulates.
      conv_backward_weight(dw.data(), x.data(), g.data(), d, c.batch, ws, k);
      std::vector<double> twice(dw_want);
      for (double& v : twice) v *= 2.0;
      EXPECT_LT(rel(dw, twice), 1e-5);
    }
  }
}

TEST(ResConv, U8InputIsDividedBy255) {
  const ConvDims d = make_conv_dims(11, 9, 3, 20, 7, 2, 3);
  const int batch = 2;
  const auto px = random_u8(static_cast<size_t>(batch) * 11 * 9 * 3, 4);
  std::vector<float> xf(px.size());
  for (size_t i = 0; i < px.size(); ++i) xf[i] = static_cast<float>(px[i]) / 255.0f;
  const auto w = random_vec(49 * 3 * 20, 5);
  const auto g = random_vec(static_cast<size_t>(batch) * d.oh * d.ow * 20, 6);
  for (Isa isa : all_isas()) {
    const Table& k = table_for(isa);
    ResConvWorkspace ws;
    std::vector<float> a(static_cast<size_t>(batch) * d.oh * d.ow * 20), b(a.size());
    std::vector<float> dwa(w.size(), 0.0f), dwb(w.size(), 0.0f);
    conv_forward(a.data(), xf.data(), w.data(), d, batch, ws, k);
    conv_forward_u8(b.data(), px.data(), w.data(), d, batch, ws, k);
    EXPECT_EQ(a, b) << isa_name(isa);
    conv_backward_weight(dwa.data(), xf.data(), g.data(), d, batch, ws, k);
    conv_backward_weight_u8(dwb.data(), px.data(), g.data(), d, batch, ws, k);
    EXPECT_EQ(dwa, dwb) << isa_name(isa);
  }
}

TEST(ResConv, ThreadCountDoesNotChangeResults) {
  const ConvDims d = make_conv_dims(21, 21, 16, 70, 3, 2, 1);  // two channel blocks, one ragged
  const int batch = 37;  // several weight-gradient partials and a ragged last one
  ASSERT_GT((batch + conv_wgrad_chunk(d, batch) - 1) / conv_wgrad_chunk(d, batch), 2);
  const auto x = random_vec(static_cast<size_t>(batch) * 21 * 21 * 16, 7);
  const auto w = random_vec(9 * 16 * 70, 8);
  const auto g = random_vec(static_cast<size_t>(batch) * d.oh * d.ow * 70, 9);
  std::vector<float> y[2], din[2], dw[2];
  for (int t = 0; t < 2; ++t) {
    test::Threads limit(t + 1);
    ResConvWorkspace ws;
    y[t].resize(g.size());
    din[t].resize(x.size());
    dw[t].assign(w.size(), 0.0f);
    conv_forward(y[t].data(), x.data(), w.data(), d, batch, ws);
    conv_backward_input(din[t].data(), g.data(), w.data(), d, batch, ws);
    conv_backward_weight(dw[t].data(), x.data(), g.data(), d, batch, ws);
  }
  EXPECT_EQ(y[0], y[1]);
  EXPECT_EQ(din[0], din[1]);
  EXPECT_EQ(dw[0], dw[1]);
}

// ---- bf16 -----------------------------------------------------------------------------------
//
// The bound of tests/learn/test_bf16.cpp (README "bf16 mixed precision"): per output,
//   |bf16 - fp32| <= (2^-7 + 2^-16 + 2 gamma_K) S + 2^-23 |fp32|,   S = sum |x| |w|,
// K the reduction length (forward K K Cin, input gradient K K Cout, weight gradient B OH OW),
// fp32 = the reference table's fp32 result, S = the double oracle on the absolute values. The
// SIMD bf16 kernels are also held to their scalar twins (the reference table's bf16 entries, the
// same rounded operands and the same per-output order): they may differ only by how VDPBF16PS
// rounds inside a pair, at most 2 gamma_K S' (S' = S of the rounded operands <= (1 + 2^-7 +
// 2^-16) S).

double gamma_k(double k) { return k * 0x1p-24 / (1.0 - k * 0x1p-24); }

std::vector<float> abs_of(std::vector<float> v) {
  for (float& x : v) x = std::fabs(x);
  return v;
}

// Checks got against want within c s + 2^-23 |want| + 1e-30; returns max |got - want| / (2^-7 s).
double within(const std::vector<float>& got, const std::vector<float>& want,
              const std::vector<double>& s, double c, const char* what) {
  double used = 0.0;
  for (size_t i = 0; i < want.size(); ++i) {
    const double e = std::fabs(static_cast<double>(got[i]) - want[i]);
    const double bound = c * s[i] + 0x1p-23 * std::fabs(want[i]) + 1e-30;
    if (!(e <= bound)) {
      ADD_FAILURE() << what << " [" << i << "]: " << got[i] << " vs " << want[i] << ", |diff| " << e
                    << " > bound " << bound;
      return used;
    }
    if (s[i] > 0) used = std::max(used, e / (0x1p-7 * s[i]));
  }
  return used;
}

bool have_bf16() { return isa_supported(Isa::avx512bf16); }

// The kCases plus every distinct convolution of ResNet-18 at 84 x 84 (batch 2 or an odd 3 that
// leaves a weight-gradient image pair with one image).
std::vector<Case> bf16_cases() {
  std::vector<Case> v(std::begin(kCases), std::end(kCases));
  for (const Case& c : {Case{84, 84, 3, 64, 7, 2, 3, 1}, Case{21, 21, 64, 64, 3, 1, 1, 3},
                        Case{21, 21, 64, 128, 3, 2, 1, 2}, Case{11, 11, 128, 128, 3, 1, 1, 2},
                        Case{21, 21, 64, 128, 1, 2, 0, 3}, Case{11, 11, 128, 256, 3, 2, 1, 2},
                        Case{6, 6, 256, 256, 3, 1, 1, 2}, Case{6, 6, 256, 512, 3, 2, 1, 3},
                        Case{3, 3, 512, 512, 3, 1, 1, 2}, Case{11, 11, 128, 256, 1, 2, 0, 2},
                        Case{6, 6, 256, 512, 1, 2, 0, 2}, Case{8, 9, 7, 5, 7, 2, 3, 3},
                        Case{5, 6, 3, 65, 3, 2, 1, 1}, Case{4, 5, 33, 7, 3, 1, 1, 5}}) {
    v.push_back(c);
  }
  return v;
}

TEST(ResConvBf16, WithinTheBoundOfFp32AndOfTheScalarTwins) {
  if (!have_bf16()) GTEST_SKIP() << "this CPU has no AVX512_BF16: no bf16 ResNet kernels to test";
  const ResTable& ref = res_table(table_for(Isa::reference));
  const ResTable& simd = res_table(table_for(Isa::avx512bf16));
  double used[3] = {0, 0, 0}, twin[3] = {0, 0, 0};
  for (const Case& c : bf16_cases()) {
    const ConvDims d = make_conv_dims(c.ih, c.iw, c.cin, c.cout, c.k, c.stride, c.pad);
    char label[96];
    std::snprintf(label, sizeof label, "%dx%d/%d pad %d, %dx%dx%d -> %d, batch %d", c.k, c.k,
                  c.stride, c.pad, c.ih, c.iw, c.cin, c.cout, c.batch);
    SCOPED_TRACE(label);
    const auto x = random_vec(static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin, 31);
    const auto w = random_vec(static_cast<size_t>(c.k) * c.k * c.cin * c.cout, 32, 0.3f);
    const auto g = random_vec(static_cast<size_t>(c.batch) * d.oh * d.ow * c.cout, 33);
    const std::vector<double> s_fwd = oracle_fwd(abs_of(x), abs_of(w), d, c.batch);
    std::vector<double> s_din, s_dw;
    oracle_bwd(s_din, s_dw, abs_of(x), abs_of(w), abs_of(g), d, c.batch);
    const double k_len[3] = {double(c.k) * c.k * c.cin, double(c.k) * c.k * c.cout,
                             double(c.batch) * d.oh * d.ow};
    const std::vector<double>* s[3] = {&s_fwd, &s_din, &s_dw};
    std::vector<float> r[3][3];  // [fp32 reference, bf16 twin, bf16 simd][fwd, din, dw]
    const ResTable* tabs[3] = {&ref, &ref, &simd};
    for (int v = 0; v < 3; ++v) {
      const Precision p = v == 0 ? Precision::fp32 : Precision::bf16;
      ResConvWorkspace ws;
      r[v][0].assign(s_fwd.size(), std::nanf(""));
      r[v][1].assign(x.size(), std::nanf(""));
      r[v][2].assign(w.size(), 0.25f);  // accumulates into a non-zero gradient
      conv_forward(r[v][0].data(), x.data(), w.data(), d, c.batch, ws, *tabs[v], p);
      conv_backward_input(r[v][1].data(), g.data(), w.data(), d, c.batch, ws, *tabs[v], p);
      conv_backward_weight(r[v][2].data(), x.data(), g.data(), d, c.batch, ws, *tabs[v], p);
    }
    const char* names[3] = {"forward", "input gradient", "weight gradient"};
    for (int o = 0; o < 3; ++o) {
      std::vector<double> sw = *s[o];
      if (o == 2) {
        for (double& v : sw) v += 0.25;  // the |0.25| the result was added to
      }
      const double c_bound = 0x1p-7 + 0x1p-16 + 2.0 * gamma_k(k_len[o]);
      for (int v = 1; v < 3; ++v) {
        used[o] = std::max(used[o], within(r[v][o], r[0][o], sw, c_bound, names[o]));
      }
      const double c_twin = 2.0 * gamma_k(k_len[o] + 1) * (1.0 + 0x1p-7 + 0x1p-16);
      twin[o] = std::max(twin[o], within(r[2][o], r[1][o], sw, c_twin, names[o]));
    }
    // bf16 is really bf16: it differs from fp32 somewhere.
    EXPECT_NE(r[2][0], r[0][0]);
  }
  std::printf("bf16 ResNet convs: |bf16 - fp32| / (2^-7 S) at most %.3f (forward), %.3f (input "
              "gradient), %.3f (weight gradient); |simd - twin| / (2^-7 S) at most %.2g %.2g %.2g\n",
              used[0], used[1], used[2], twin[0], twin[1], twin[2]);
}

TEST(ResConvBf16, U8InputIsDividedBy255) {
  if (!have_bf16()) GTEST_SKIP() << "this CPU has no AVX512_BF16";
  const ConvDims d = make_conv_dims(11, 9, 3, 20, 7, 2, 3);
  const int batch = 3;
  const auto px = random_u8(static_cast<size_t>(batch) * 11 * 9 * 3, 34);
  std::vector<float> xf(px.size());
  for (size_t i = 0; i < px.size(); ++i) xf[i] = static_cast<float>(px[i]) / 255.0f;
  const auto w = random_vec(49 * 3 * 20, 35);
  const auto g = random_vec(static_cast<size_t>(batch) * d.oh * d.ow * 20, 36);
  for (Isa isa : {Isa::reference, Isa::avx512bf16}) {
    const ResTable& t = res_table(table_for(isa));
    ResConvWorkspace ws;
    std::vector<float> a(static_cast<size_t>(batch) * d.oh * d.ow * 20), b(a.size());
    std::vector<float> dwa(w.size(), 0.0f), dwb(w.size(), 0.0f);
    conv_forward(a.data(), xf.data(), w.data(), d, batch, ws, t, Precision::bf16);
    conv_forward_u8(b.data(), px.data(), w.data(), d, batch, ws, t, Precision::bf16);
    EXPECT_EQ(a, b) << isa_name(isa);
    conv_backward_weight(dwa.data(), xf.data(), g.data(), d, batch, ws, t, Precision::bf16);
    conv_backward_weight_u8(dwb.data(), px.data(), g.data(), d, batch, ws, t, Precision::bf16);
    EXPECT_EQ(dwa, dwb) << isa_name(isa);
  }
}

TEST(ResConvBf16, ThreadCountDoesNotChangeResults) {
  if (!have_bf16()) GTEST_SKIP() << "this CPU has no AVX512_BF16";
  const ConvDims d = make_conv_dims(21, 21, 16, 70, 3, 2, 1);
  const int batch = 37;  // several partials, a ragged last one, a last image pair of one image
  const int chunk = conv_wgrad_chunk(d, batch, Precision::bf16);
  ASSERT_EQ(chunk % 2, 0);
  ASSERT_GT((batch + chunk - 1) / chunk, 2);
  const auto x = random_vec(static_cast<size_t>(batch) * 21 * 21 * 16, 37);
  const auto w = random_vec(9 * 16 * 70, 38);
  const auto g = random_vec(static_cast<size_t>(batch) * d.oh * d.ow * 70, 39);
  const Table& k = table_for(Isa::avx512bf16);
  std::vector<float> y[2], din[2], dw[2];
  for (int t = 0; t < 2; ++t) {
    test::Threads limit(t + 1);
    ResConvWorkspace ws;
    y[t].resize(g.size());
    din[t].resize(x.size());
    dw[t].assign(w.size(), 0.0f);
    conv_forward(y[t].data(), x.data(), w.data(), d, batch, ws, k, Precision::bf16);
    conv_backward_input(din[t].data(), g.data(), w.data(), d, batch, ws, k, Precision::bf16);
    conv_backward_weight(dw[t].data(), x.data(), g.data(), d, batch, ws, k, Precision::bf16);
  }
  EXPECT_EQ(y[0], y[1]);
  EXPECT_EQ(din[0], din[1]);
  EXPECT_EQ(dw[0], dw[1]);
}

TEST(ResConvBf16, RefusedWithoutBf16Kernels) {
  const ConvDims d = make_conv_dims(9, 9, 3, 8, 3, 1, 1);
  std::vector<float> x(81 * 3, 0.5f), w(9 * 3 * 8, 0.1f), y(81 * 8);
  ResConvWorkspace ws;
  for (Isa isa : all_isas()) {
    SCOPED_TRACE(isa_name(isa));
    // The fp32 tables: refused by the Table overload (kernels::bf16_supported).
    EXPECT_THROW(conv_forward(y.data(), x.data(), w.data(), d, 1, ws, table_for(isa), Precision::bf16),
                 Error);
    EXPECT_THROW(conv_backward_input(x.data(), y.data(), w.data(), d, 1, ws, table_for(isa),
                                     Precision::bf16),
                 Error);
  }
  // The avx2 / avx512 ResNet tables have no bf16 entries.
  if (isa_supported(Isa::avx2)) {
    EXPECT_THROW(conv_backward_weight(w.data(), x.data(), y.data(), d, 1, ws,
                                      res_table(table_for(Isa::avx2)), Precision::bf16),
                 Error);
  }
}

// ---- BatchNorm --------------------------------------------------------------------------------

TEST(ResBatchNorm, TrainForwardMatchesTheDefinition) {
  const int64_t rows = 2 * 5 * 7;  // B H W
  for (int c : {3, 16, 37}) {
    for (Isa isa : all_isas()) {
      char label[64];
      std::snprintf(label, sizeof label, "%s C %d", isa_name(isa), c);
      SCOPED_TRACE(label);
      const Table& k = table_for(isa);
      auto x = random_vec(static_cast<size_t>(rows) * c, 10, 3.0f);
      for (size_t i = 0; i < x.size(); ++i) x[i] += 1.5f;  // non-zero mean
      const auto gamma = random_vec(static_cast<size_t>(c), 11);
      const auto beta = random_vec(static_cast<size_t>(c), 12);
      const auto res = random_vec(x.size(), 13);
      std::vector<float> rm(static_cast<size_t>(c), 0.25f), rv(static_cast<size_t>(c), 2.0f);
      std::vector<float> y(x.size()), mean(static_cast<size_t>(c)), rstd(static_cast<size_t>(c));
      batchnorm_forward_train(y.data(), mean.data(), rstd.data(), rm.data(), rv.data(), x.data(),
                              gamma.data(), beta.data(), res.data(), true, rows, c, 0.1f, 1e-5f, k);
      for (int i = 0; i < c; ++i) {
        double m = 0.0, v = 0.0;
        for (int64_t r = 0; r < rows; ++r) m += x[static_cast<size_t>(r * c + i)];
        m /= static_cast<double>(rows);
        for (int64_t r = 0; r < rows; ++r) {
          const double e = x[static_cast<size_t>(r * c + i)] - m;
          v += e * e;
        }
        const double var = v / static_cast<double>(rows);
        EXPECT_NEAR(mean[static_cast<size_t>(i)], m, 1e-6 * (1 + std::fabs(m)));
        EXPECT_NEAR(rstd[static_cast<size_t>(i)], 1.0 / std::sqrt(var + 1e-5), 1e-6);
        EXPECT_NEAR(rm[static_cast<size_t>(i)], 0.9 * 0.25 + 0.1 * m, 1e-6);
        EXPECT_NEAR(rv[static_cast<size_t>(i)], 0.9 * 2.0 + 0.1 * v / static_cast<double>(rows - 1), 1e-6);
        for (int64_t r = 0; r < rows; ++r) {
          const size_t o = static_cast<size_t>(r * c + i);
          const double want = std::max(0.0, gamma[static_cast<size_t>(i)] * (x[o] - m) / std::sqrt(var + 1e-5) +
                                                beta[static_cast<size_t>(i)] + res[o]);
          EXPECT_NEAR(y[o], want, 2e-6 * (1 + std::fabs(want)));
        }
      }
    }
  }
}

TEST(ResBatchNorm, EvalUsesRunningStatistics) {
  const int64_t rows = 9;
  const int c = 5;
  const auto x = random_vec(rows * c, 14, 2.0f);
  const std::vector<float> gamma{1, 2, -1, 0.5f, 3}, beta{0, 1, -1, 2, 0.5f};
  const std::vector<float> rm{0.1f, -0.2f, 0.3f, 1, 0}, rv{1, 4, 0.25f, 2, 9};
  std::vector<float> y(x.size()), mean(c), rstd(c);
  batchnorm_forward_eval(y.data(), mean.data(), rstd.data(), rm.data(), rv.data(), x.data(),
                         gamma.data(), beta.data(), nullptr, false, rows, c);
  for (int64_t r = 0; r < rows; ++r)
    for (int i = 0; i < c; ++i) {
      const size_t o = static_cast<size_t>(r * c + i);
      const double want = gamma[i] * (x[o] - rm[i]) / std::sqrt(rv[i] + 1e-5) + beta[i];
      EXPECT_NEAR(y[o], want, 2e-6 * (1 + std::fabs(want)));
    }
  EXPECT_EQ(mean, rm);
}

TEST(ResBatchNorm, ThreadCountAndTableDoNotChangeResults) {
  const int64_t rows = 5000;  // several partial chunks
  const int c = 64;
  const auto x = random_vec(rows * c, 15);
  const auto dy = random_vec(rows * c, 16);
  const auto gamma = random_vec(c, 17);
  const auto beta = random_vec(c, 18);
  std::vector<float> out[2], dx[2], dg[2];
  for (int t = 0; t < 2; ++t) {
    test::Threads limit(t + 1);
    std::vector<float> rm(c, 0.0f), rv(c, 1.0f), mean(c), rstd(c), db(c, 0.0f);
    out[t].resize(x.size());
    dx[t].resize(x.size());
    dg[t].assign(c, 0.0f);
    batchnorm_forward_train(out[t].data(), mean.data(), rstd.data(), rm.data(), rv.data(), x.data(),
                            gamma.data(), beta.data(), nullptr, true, rows, c);
    batchnorm_backward(dx[t].data(), nullptr, dg[t].data(), db.data(), dy.data(), out[t].data(),
                       x.data(), mean.data(), rstd.data(), gamma.data(), true, true, rows, c);
  }
  EXPECT_EQ(out[0], out[1]);
  EXPECT_EQ(dx[0], dx[1]);
  EXPECT_EQ(dg[0], dg[1]);
}

// ---- pooling ----------------------------------------------------------------------------------

TEST(ResPool, MaxPoolMatchesTheDefinitionAndTies) {
  for (int h : {1, 2, 5, 8}) {
    const int w = h + 1, c = 3, batch = 2, oh = (h - 1) / 2 + 1, ow = (w - 1) / 2 + 1;
    auto x = random_vec(static_cast<size_t>(batch) * h * w * c, 19);
    for (size_t i = 0; i < x.size(); i += 3) x[i] = 0.0f;  // ties in channel 0
    std::vector<float> y(static_cast<size_t>(batch) * oh * ow * c);
    std::vector<int32_t> arg(y.size());
    maxpool3x3s2_forward(y.data(), arg.data(), x.data(), batch, h, w, c);
    for (int b = 0; b < batch; ++b)
      for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox)
          for (int i = 0; i < c; ++i) {
            float best = -std::numeric_limits<float>::infinity();
            int at = -1;
            for (int iy = 2 * oy - 1; iy <= 2 * oy + 1; ++iy)
              for (int ix = 2 * ox - 1; ix <= 2 * ox + 1; ++ix) {
                if (iy < 0 || iy >= h || ix < 0 || ix >= w) continue;
                const float v = x[((static_cast<size_t>(b) * h + iy) * w + ix) * c + i];
                if (at < 0 || v > best) {
                  best = v;
                  at = iy * w + ix;
                }
              }
            const size_t o = ((static_cast<size_t>(b) * oh + oy) * ow + ox) * c + i;
            EXPECT_EQ(y[o], best);
            EXPECT_EQ(arg[o], at);
          }
    // Backward: each output's gradient lands on its winner; overlapping windows add.
    const auto dy = random_vec(y.size(), 20);
    std::vector<float> dx(x.size(), std::nanf(""));
    maxpool3x3s2_backward(dx.data(), dy.data(), arg.data(), batch, h, w, c);
    std::vector<double> want(x.size(), 0.0);
    for (int b = 0; b < batch; ++b)
      for (size_t p = 0; p < static_cast<size_t>(oh) * ow; ++p)
        for (int i = 0; i < c; ++i) {
          const size_t o = (static_cast<size_t>(b) * oh * ow + p) * c + i;
          want[(static_cast<size_t>(b) * h * w + static_cast<size_t>(arg[o])) * c + i] += dy[o];
        }
    for (size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(dx[i], want[i], 1e-6);
  }
}

TEST(ResPool, AveragePool) {
  const int batch = 3, hw = 9, c = 5;
  const auto x = random_vec(batch * hw * c, 21);
  std::vector<float> y(batch * c);
  avgpool_forward(y.data(), x.data(), batch, hw, c);
  for (int b = 0; b < batch; ++b)
    for (int i = 0; i < c; ++i) {
      double s = 0.0;
      for (int p = 0; p < hw; ++p) s += x[static_cast<size_t>((b * hw + p) * c + i)];
      EXPECT_NEAR(y[static_cast<size_t>(b * c + i)], s / hw, 1e-6);
    }
  const auto dy = random_vec(y.size(), 22);
  std::vector<float> dx(x.size());
  avgpool_backward(dx.data(), dy.data(), batch, hw, c);
  EXPECT_FLOAT_EQ(dx[static_cast<size_t>((2 * hw + 4) * c + 3)], dy[2 * c + 3] / 9.0f);
}

// ---- finite differences -------------------------------------------------------------------------

// Central differences of L = sum(R * f(x)) in double against grad, over `samples` coordinates;
// `kinked` says when a perturbation crossed a ReLU / max-pool decision (then the coordinate is
// skipped).
void fd_check(const char* what, std::vector<float>& x, const std::vector<float>& grad,
              const std::function<double()>& loss, const std::function<uint64_t()>& pattern,
              double h, int samples = 24) {
  SCOPED_TRACE(what);
  double scale = 0.0;
  for (float g : grad) scale = std::max(scale, std::fabs(static_cast<double>(g)));
  const uint64_t base = pattern();
  int checked = 0;
  for (size_t j = 0; j < x.size() && checked < samples; ++j) {
    const size_t i = (j * 7919 + 3) % x.size();
    const float saved = x[i];
    x[i] = saved + static_cast<float>(h);
    const double lp = loss();
    const bool kp = pattern() != base;
    x[i] = saved - static_cast<float>(h);
    const double lm = loss();
    const bool km = pattern() != base;
    x[i] = saved;
    if (kp || km) continue;
    const double num = (lp - lm) / (2 * h);
    EXPECT_NEAR(num, grad[i], 1e-3 * scale + 1e-2 * std::fabs(num) + 1e-5 / h) << "coordinate " << i;
    ++checked;
  }
  EXPECT_GE(checked, samples / 2);
}

double dotd(const std::vector<float>& a, const std::vector<float>& r) {
  double s = 0.0;
  for (size_t i = 0; i < a.size(); ++i) s += static_cast<double>(a[i]) * r[i];
  return s;
}

uint64_t sign_hash(const std::vector<float>& a) {
  uint64_t h = 1469598103934665603ull;
  for (float v : a) h = (h ^ (v > 0.0f ? 0x9Eu : 0x1u)) * 1099511628211ull;
  return h;
}

TEST(ResGradCheck, Conv) {
  for (const Case& c : {Case{9, 8, 3, 5, 7, 2, 3, 2}, Case{6, 5, 4, 6, 3, 1, 1, 2},
                        Case{7, 7, 5, 3, 3, 2, 1, 2}, Case{6, 7, 4, 5, 1, 2, 0, 2}}) {
    const ConvDims d = make_conv_dims(c.ih, c.iw, c.cin, c.cout, c.k, c.stride, c.pad);
    auto x = random_vec(static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin, 23);
    auto w = random_vec(static_cast<size_t>(c.k) * c.k * c.cin * c.cout, 24);
    const auto r = random_vec(static_cast<size_t>(c.batch) * d.oh * d.ow * c.cout, 25);
    ResConvWorkspace ws;
    std::vector<float> y(r.size()), din(x.size()), dw(w.size(), 0.0f);
    auto loss = [&] {
      conv_forward(y.data(), x.data(), w.data(), d, c.batch, ws);
      return dotd(y, r);
    };
    conv_backward_input(din.data(), r.data(), w.data(), d, c.batch, ws);
    conv_backward_weight(dw.data(), x.data(), r.data(), d, c.batch, ws);
    char name[64];
    std::snprintf(name, sizeof name, "k%d s%d input", c.k, c.stride);
    fd_check(name, x, din, loss, [] { return uint64_t{0}; }, 1e-2);
    std::snprintf(name, sizeof name, "k%d s%d weight", c.k, c.stride);
    fd_check(name, w, dw, loss, [] { return uint64_t{0}; }, 1e-2);
  }
}

TEST(ResGradCheck, BatchNormTrainAndEvalWithResidualAndRelu) {
  const int64_t rows = 3 * 4 * 5;
  const int c = 6;
  for (bool training : {true, false}) {
    for (bool relu : {false, true}) {
      auto x = random_vec(static_cast<size_t>(rows) * c, 26, 2.0f);
      auto gamma = random_vec(c, 27);
      auto beta = random_vec(c, 28);
      auto res = random_vec(x.size(), 29);
      const auto r = random_vec(x.size(), 30);
      std::vector<float> y(x.size()), mean(c), rstd(c);
      const std::vector<float> rm0{0.1f, 0.2f, -0.3f, 0, 0.5f, -1}, rv0{1, 2, 0.5f, 3, 1, 0.7f};
      auto fwd = [&] {
        std::vector<float> rm(rm0), rv(rv0);
        if (training) {
          batchnorm_forward_train(y.data(), mean.data(), rstd.data(), rm.data(), rv.data(), x.data(),
                                  gamma.data(), beta.data(), res.data(), relu, rows, c);
        } else {
          batchnorm_forward_eval(y.data(), mean.data(), rstd.data(), rm.data(), rv.data(), x.data(),
                                 gamma.data(), beta.data(), res.data(), relu, rows, c);
        }
      };
      auto loss = [&] {
        fwd();
        return dotd(y, r);
      };
      auto pat = [&] { return relu ? sign_hash(y) : uint64_t{0}; };
      fwd();
      std::vector<float> dx(x.size()), dres(x.size()), dg(c, 0.0f), db(c, 0.0f);
      batchnorm_backward(dx.data(), dres.data(), dg.data(), db.data(), r.data(), y.data(), x.data(),
                         mean.data(), rstd.data(), gamma.data(), relu, training, rows, c);
      const char* mode = training ? (relu ? "train relu" : "train") : (relu ? "eval relu" : "eval");
      SCOPED_TRACE(mode);
      fd_check("x", x, dx, loss, pat, 1e-3);
      fd_check("residual", res, dres, loss, pat, 1e-3);
      fd_check("gamma", gamma, dg, loss, pat, 1e-3, 6);
      fd_check("beta", beta, db, loss, pat, 1e-3, 6);
    }
  }
}

TEST(ResGradCheck, Pools) {
  const int batch = 2, h = 7, w = 6, c = 3, oh = 4, ow = 3;
  auto x = random_vec(static_cast<size_t>(batch) * h * w * c, 31);
  const auto r = random_vec(static_cast<size_t>(batch) * oh * ow * c, 32);
  std::vector<float> y(r.size()), dx(x.size());
  std::vector<int32_t> arg(r.size());
  auto loss = [&] {
    maxpool3x3s2_forward(y.data(), arg.data(), x.data(), batch, h, w, c);
    return dotd(y, r);
  };
  auto pat = [&] {
    uint64_t hsh = 0;
    for (int32_t a : arg) hsh = hsh * 31 + static_cast<uint64_t>(a);
    return hsh;
  };
  loss();
  maxpool3x3s2_backward(dx.data(), r.data(), arg.data(), batch, h, w, c);
  fd_check("maxpool", x, dx, loss, pat, 1e-3);
  const auto ra = random_vec(static_cast<size_t>(batch) * c, 33);
  std::vector<float> ya(ra.size()), dxa(x.size());
  auto aloss = [&] {
    avgpool_forward(ya.data(), x.data(), batch, h * w, c);
    return dotd(ya, ra);
  };
  avgpool_backward(dxa.data(), ra.data(), batch, h * w, c);
  fd_check("avgpool", x, dxa, aloss, [] { return uint64_t{0}; }, 1e-2);
}

}  // namespace
}  // namespace hands::kernels
