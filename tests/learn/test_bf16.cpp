// bf16 mixed precision: every bf16 kernel of every bf16 table this CPU runs (avx512bf16, amx)
// against the fp32 reference within the rounding bound below; thread-count determinism; bf16 is
// really bf16 (not fp32); the layers and the agent with precision = bf16; the refusal on tables
// without bf16. Everything that needs bf16 kernels skips, naming why, on CPUs without them.
//
// The bound. bf16 keeps 8 significant bits (7 stored + the implicit one), so rounding to nearest
// even moves an operand by a relative error |d| <= 2^-8, and a product of two rounded operands by
// |(1 + d1)(1 + d2) - 1| <= 2^-7 + 2^-16 of |x w|. bf16 x bf16 products are exact in fp32; the
// sums of K of them in fp32, in whatever order, are off by at most gamma_K = K 2^-24 / (1 - K
// 2^-24) of sum |x w| (the fp32 reference has the same kind of error, in its own order). So
//   |bf16 - fp32| <= (2^-7 + 2^-16 + 2 gamma_K) S + 2^-23 |fp32|,     S = sum |x| |w|,
// where K is the reduction length (conv forward 9 Cin, input gradient 9 Cout, weight gradient
// batch OH OW, Linear forward k, dx n, dw batch), the last term covers adding into a non-zero
// output (bias, accumulated gradients) and S is computed by the reference kernels on the
// operands' absolute values. (VCVTNEPS2BF16 and VDPBF16PS also flush values below 2^-126 to zero:
// an absolute error far below the 1e-30 slack added for it.)
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/nn/layers.hpp"
#include "tests/learn/test_util.hpp"
#include "tests/learn/replay_util.hpp"

namespace hands::kernels {
namespace {

using test::max_err;
using test::random_u8;
using test::random_vec;

// The tables with bf16 entries this CPU runs.
std::vector<Isa> bf16_isas() {
  std::vector<Isa> out;
  for (Isa isa : {Isa::avx512bf16, Isa::amx}) {
    if (isa_supported(isa)) out.push_back(isa);
  }
  return out;
}

#define SKIP_WITHOUT_BF16()                                                                  \
  if (bf16_isas().empty()) GTEST_SKIP() << "this CPU has neither AVX512_BF16 nor AMX: no bf16 " \
                                           "kernels to test"

std::vector<float> abs_of(std::vector<float> v) {
  for (float& x : v) x = std::fabs(x);
  return v;
}

double gamma(double k) { return k * 0x1p-24 / (1.0 - k * 0x1p-24); }

// Checks got against want elementwise within (2^-7 + 2^-16 + 2 gamma_K) s + 2^-23 |want|;
// returns the largest |got - want| / (2^-7 s) seen (how much of the rounding term is used).
double expect_within_bound(const std::vector<float>& got, const std::vector<float>& want,
                           const std::vector<float>& s, double k, const std::string& what) {
  EXPECT_EQ(got.size(), want.size()) << what;
  EXPECT_EQ(s.size(), want.size()) << what;
  const double c = 0x1p-7 + 0x1p-16 + 2.0 * gamma(k);
  double used = 0.0;
  for (size_t i = 0; i < got.size() && i < want.size(); ++i) {
    const double e = std::fabs(static_cast<double>(got[i]) - want[i]);
    const double bound = c * s[i] + 0x1p-23 * std::fabs(want[i]) + 1e-30;
    if (!(e <= bound)) {
      ADD_FAILURE() << what << " [" << i << "]: bf16 " << got[i] << " vs fp32 " << want[i]
                    << ", |diff| " << e << " > bound " << bound;
      return used;
    }
    if (s[i] > 0) used = std::max(used, e / (0x1p-7 * s[i]));
  }
  return used;
}

size_t count_different(const std::vector<float>& a, const std::vector<float>& b) {
  size_t n = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) n += a[i] != b[i];
  return n;
}

// ---- conversions --------------------------------------------------------------------------------

// Round to nearest even on the bits (normal numbers; the hardware flushes values below 2^-126).
uint16_t bf16_ref(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  u += 0x7FFFu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

TEST(Bf16Convert, RoundToNearestEvenAndU8EqualsFp32Path) {
  SKIP_WITHOUT_BF16();
  for (Isa isa : bf16_isas()) {
    SCOPED_TRACE(isa_name(isa));
    const Table& k = table_for(isa);
    // Random normals over many binades, ties (exact halfway cases) both ways, a ragged length.
    std::vector<float> x = random_vec(1000, 41, 3.0f);
    for (size_t i = 0; i < x.size(); i += 3) x[i] *= std::ldexp(1.0f, static_cast<int>(i % 60) - 30);
    for (uint32_t m : {0x3F808000u, 0x3F818000u, 0xBF808000u, 0x40018000u}) {
      float f;
      std::memcpy(&f, &m, 4);
      x.push_back(f);
    }
    std::vector<uint16_t> got(x.size());
    k.to_bf16(got.data(), x.data(), x.size());
    for (size_t i = 0; i < x.size(); ++i) ASSERT_EQ(got[i], bf16_ref(x[i])) << i << " " << x[i];
    std::vector<uint32_t> pairs(x.size() - 1);
    k.pack_pairs(pairs.data(), x.data(), x.data() + 1, pairs.size());
    for (size_t i = 0; i < pairs.size(); ++i) {
      ASSERT_EQ(pairs[i], bf16_ref(x[i]) | static_cast<uint32_t>(bf16_ref(x[i + 1])) << 16) << i;
    }
    k.pack_pairs(pairs.data(), x.data(), nullptr, pairs.size());
    for (size_t i = 0; i < pairs.size(); ++i) ASSERT_EQ(pairs[i], bf16_ref(x[i])) << i;
    // Every uint8: the bf16 of exactly what the fp32 path (u8_to_centered) computes.
    std::vector<uint8_t> all(256 + 7);
    for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<uint8_t>(i * 37 % 256);
    for (int v = 0; v < 256; ++v) all[v] = static_cast<uint8_t>(v);
    std::vector<float> centered(all.size());
    k.u8_to_centered(centered.data(), all.data(), all.size());
    std::vector<uint16_t> want(all.size()), got8(all.size());
    k.to_bf16(want.data(), centered.data(), centered.size());
    k.u8_to_bf16(got8.data(), all.data(), all.size());
    EXPECT_EQ(got8, want);
    std::vector<uint32_t> p8(all.size() - 1);
    k.pack_pairs_u8(p8.data(), all.data(), all.data() + 1, p8.size());
    for (size_t i = 0; i < p8.size(); ++i) {
      ASSERT_EQ(p8[i], want[i] | static_cast<uint32_t>(want[i + 1]) << 16) << i;
    }
  }
}

// ---- convolutions -----------------------------------------------------------------------------

struct Shape {
  int ih, iw, cin, cout, stride, batch;
};

std::string name(const Shape& s) {
  return std::to_string(s.ih) + "x" + std::to_string(s.iw) + "x" + std::to_string(s.cin) + "->" +
         std::to_string(s.cout) + " s" + std::to_string(s.stride) + " b" + std::to_string(s.batch);
}

// The DrQ-v2 encoder's four layers (batch 2), then odd shapes: channel counts not multiples of
// 16 (and below / above the 32-channel tile), odd and tiny widths, batch 1, and batches 3 and 5
// that leave a weight-gradient sample pair with one sample.
std::vector<Shape> conv_shapes() {
  std::vector<Shape> out = {{84, 84, 9, 32, 2, 2}, {41, 41, 32, 32, 1, 2}, {39, 39, 32, 32, 1, 2},
                            {37, 37, 32, 32, 1, 2}, {3, 3, 1, 1, 1, 1},    {5, 7, 3, 5, 1, 2},
                            {9, 9, 9, 32, 2, 1},    {5, 15, 32, 32, 1, 1}, {7, 29, 9, 32, 2, 3},
                            {6, 40, 7, 33, 1, 1},   {8, 8, 32, 48, 1, 5},  {13, 17, 5, 17, 2, 1},
                            {4, 10, 13, 16, 1, 1},  {10, 27, 32, 32, 2, 1}, {5, 30, 32, 64, 1, 1},
                            {6, 21, 20, 9, 1, 3},   {12, 19, 17, 31, 2, 5}};
  for (int iw = 3; iw <= 19; iw += 2) out.push_back({4, iw, 3, 8, iw % 4 == 1 ? 2 : 1, 1});
  return out;
}

struct ConvData {
  Conv3x3Dims d;
  int batch;
  std::vector<float> in, w, b, dout, in8f;
  std::vector<uint8_t> in8;
  explicit ConvData(const Shape& s)
      : d(make_conv3x3_dims(s.ih, s.iw, s.cin, s.cout, s.stride)), batch(s.batch) {
    const size_t ni = static_cast<size_t>(s.batch) * s.ih * s.iw * s.cin;
    in = random_vec(ni, 11);
    in8 = random_u8(ni, 12);
    in8f.resize(ni);
    for (size_t i = 0; i < ni; ++i) in8f[i] = static_cast<float>(in8[i]) / 255.0f - 0.5f;
    w = random_vec(static_cast<size_t>(9) * s.cin * s.cout, 13, 0.3f);
    b = random_vec(static_cast<size_t>(s.cout), 14);
    dout = random_vec(static_cast<size_t>(s.batch) * d.oh * d.ow * d.cout, 15);
  }
  size_t out_size() const { return static_cast<size_t>(batch) * d.oh * d.ow * d.cout; }
};

struct ConvResults {
  std::vector<float> fwd, fwd_nobias, fwd8, din, dw, db, dw8, db8;
};

ConvResults run_conv(const ConvData& x, const Table& k, Precision p) {
  ConvResults r;
  const Conv3x3Dims& d = x.d;
  ConvWorkspace ws(d, x.batch);
  r.fwd.assign(x.out_size(), 0.0f);
  r.fwd_nobias.assign(x.out_size(), 0.0f);
  r.fwd8.assign(x.out_size(), 0.0f);
  conv3x3_forward(r.fwd.data(), x.in.data(), x.w.data(), x.b.data(), d, x.batch, true, k, p);
  conv3x3_forward(r.fwd_nobias.data(), x.in.data(), x.w.data(), nullptr, d, x.batch, false, k, p);
  conv3x3_forward_u8(r.fwd8.data(), x.in8.data(), x.w.data(), x.b.data(), d, x.batch, false, k, p);
  r.din.assign(x.in.size(), 0.0f);
  conv3x3_backward_input(r.din.data(), x.dout.data(), x.w.data(), d, x.batch, ws, k, p);
  r.dw.assign(x.w.size(), 0.5f);  // accumulation: starts non-zero on purpose
  r.db.assign(x.b.size(), 0.25f);
  conv3x3_backward_weight(r.dw.data(), r.db.data(), x.in.data(), x.dout.data(), d, x.batch, ws, k,
                          p);
  r.dw8.assign(x.w.size(), 0.0f);
  r.db8.assign(x.b.size(), 0.0f);
  conv3x3_backward_weight_u8(r.dw8.data(), r.db8.data(), x.in8.data(), x.dout.data(), d, x.batch,
                             ws, k, p);
  return r;
}

TEST(Bf16Conv, WithinRoundingBoundOfReference) {
  SKIP_WITHOUT_BF16();
  const Table& ref = table_for(Isa::reference);
  for (Isa isa : bf16_isas()) {
    const Table& k = table_for(isa);
    double used = 0.0;
    for (const Shape& s : conv_shapes()) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + name(s));
      const ConvData x(s);
      const Conv3x3Dims& d = x.d;
      const ConvResults a = run_conv(x, k, Precision::bf16);
      const ConvResults e = run_conv(x, ref, Precision::fp32);
      // S = sum |x| |w| per output, from the reference on absolute values.
      const auto aw = abs_of(x.w), ai = abs_of(x.in), ai8 = abs_of(x.in8f), ag = abs_of(x.dout);
      std::vector<float> s_fwd(x.out_size()), s_fwd8(x.out_size()), s_din(x.in.size());
      std::vector<float> s_dw(x.w.size(), 0.0f), s_db(x.b.size(), 0.0f);
      std::vector<float> s_dw8(x.w.size(), 0.0f);
      ConvWorkspace ws(d, x.batch);
      conv3x3_forward(s_fwd.data(), ai.data(), aw.data(), nullptr, d, x.batch, false, ref);
      conv3x3_forward(s_fwd8.data(), ai8.data(), aw.data(), nullptr, d, x.batch, false, ref);
      conv3x3_backward_input(s_din.data(), ag.data(), aw.data(), d, x.batch, ws, ref);
      conv3x3_backward_weight(s_dw.data(), s_db.data(), ai.data(), ag.data(), d, x.batch, ws, ref);
      conv3x3_backward_weight(s_dw8.data(), s_db.data(), ai8.data(), ag.data(), d, x.batch, ws, ref);
      const double k_fwd = 9.0 * d.cin, k_din = 9.0 * d.cout;
      const double k_dw = static_cast<double>(x.batch) * d.oh * d.ow;
      used = std::max(used, expect_within_bound(a.fwd, e.fwd, s_fwd, k_fwd, "forward"));
      used = std::max(used, expect_within_bound(a.fwd_nobias, e.fwd_nobias, s_fwd, k_fwd, "forward, no bias"));
      used = std::max(used, expect_within_bound(a.fwd8, e.fwd8, s_fwd8, k_fwd, "forward u8"));
      used = std::max(used, expect_within_bound(a.din, e.din, s_din, k_din, "input gradient"));
      used = std::max(used, expect_within_bound(a.dw, e.dw, s_dw, k_dw, "weight gradient"));
      used = std::max(used, expect_within_bound(a.dw8, e.dw8, s_dw8, k_dw, "weight gradient u8"));
      // Bias gradients are fp32 sums of dout in both.
      EXPECT_LE(max_err(a.db, e.db, 1e-5, 1e-5), 1.0);
      EXPECT_LE(max_err(a.db8, e.db8, 1e-5, 1e-5), 1.0);
    }
    std::printf("%s conv: largest error %.2f x 2^-7 sum|x||w|\n", isa_name(isa), used);
  }
}

// bf16 is really bf16: on random data every bf16 product differs from the same table's fp32 one
// somewhere (a table that silently ran fp32 would fail here), at the DrQ-v2 shapes.
TEST(Bf16Conv, DiffersFromFp32) {
  SKIP_WITHOUT_BF16();
  for (Isa isa : bf16_isas()) {
    const Table& k = table_for(isa);
    for (const Shape& s : {Shape{84, 84, 9, 32, 2, 2}, Shape{41, 41, 32, 32, 1, 2}}) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + name(s));
      const ConvData x(s);
      const ConvResults a = run_conv(x, k, Precision::bf16), f = run_conv(x, k, Precision::fp32);
      EXPECT_GT(count_different(a.fwd_nobias, f.fwd_nobias), a.fwd.size() / 2);
      EXPECT_GT(count_different(a.fwd8, f.fwd8), a.fwd8.size() / 2);
      EXPECT_GT(count_different(a.din, f.din), a.din.size() / 2);
      EXPECT_GT(count_different(a.dw, f.dw), a.dw.size() / 2);
      EXPECT_GT(count_different(a.dw8, f.dw8), a.dw8.size() / 2);
    }
  }
}

TEST(Bf16Conv, BitIdenticalFor1And2Threads) {
  SKIP_WITHOUT_BF16();
  for (Isa isa : bf16_isas()) {
    SCOPED_TRACE(isa_name(isa));
    const Table& k = table_for(isa);
    for (const Shape& s : {Shape{12, 20, 32, 32, 1, 9}, Shape{21, 21, 9, 32, 2, 7}}) {
      const ConvData x(s);
      ConvResults one, two;
      {
        test::Threads limit(1);
        one = run_conv(x, k, Precision::bf16);
      }
      {
        test::Threads limit(2);
        two = run_conv(x, k, Precision::bf16);
      }
      EXPECT_EQ(one.fwd, two.fwd);
      EXPECT_EQ(one.fwd8, two.fwd8);
      EXPECT_EQ(one.din, two.din);
      EXPECT_EQ(one.dw, two.dw);
      EXPECT_EQ(one.db, two.db);
      EXPECT_EQ(one.dw8, two.dw8);
    }
  }
}

// ---- Linear -----------------------------------------------------------------------------------

struct LinShape {
  int batch, k, n;
};

// DrQ-v2's trunk (39200 -> 50, VIB 100), actor / critic heads (repr 116 (+4) -> 1024 -> 1024 ->
// 4 / 1), then odd ones: k, n not multiples of 16 or 32, batch 1, batches past the 32-row chunk.
std::vector<LinShape> linear_shapes() {
  return {{37, 39200, 50}, {5, 39200, 100}, {40, 116, 1024}, {40, 1024, 1024}, {40, 1024, 4},
          {33, 1024, 1},   {1, 1, 1},       {1, 7, 3},       {2, 16, 4},       {3, 17, 5},
          {5, 33, 9},      {7, 65, 50},     {9, 100, 13},    {33, 129, 2},     {40, 600, 7},
          {2, 2050, 50},   {3, 1031, 1},    {65, 31, 33},    {1, 4100, 17}};
}

struct LinData {
  LinShape s;
  std::vector<float> x, w, b, dy;
  explicit LinData(const LinShape& sh) : s(sh) {
    x = random_vec(static_cast<size_t>(s.batch) * s.k, 21);
    w = random_vec(static_cast<size_t>(s.n) * s.k, 22, 0.1f);
    b = random_vec(static_cast<size_t>(s.n), 23);
    dy = random_vec(static_cast<size_t>(s.batch) * s.n, 24);
  }
};

struct LinResults {
  std::vector<float> y, dx, dw, db;
};

LinResults run_linear(const LinData& d, const Table& k, Precision p) {
  const LinShape& s = d.s;
  LinResults r;
  r.y.assign(d.dy.size(), 0.0f);
  r.dx.assign(d.x.size(), 0.0f);
  r.dw.assign(d.w.size(), 0.5f);  // accumulation
  r.db.assign(d.b.size(), 0.25f);
  linear_forward(r.y.data(), d.x.data(), d.w.data(), d.b.data(), s.batch, s.k, s.n, k, p);
  linear_backward(r.dx.data(), r.dw.data(), r.db.data(), d.dy.data(), d.x.data(), d.w.data(),
                  s.batch, s.k, s.n, k, p);
  return r;
}

std::string name(const LinShape& s) {
  return std::to_string(s.batch) + "x" + std::to_string(s.k) + "->" + std::to_string(s.n);
}

TEST(Bf16Linear, WithinRoundingBoundOfReference) {
  SKIP_WITHOUT_BF16();
  const Table& ref = table_for(Isa::reference);
  for (Isa isa : bf16_isas()) {
    const Table& k = table_for(isa);
    double used = 0.0;
    for (const LinShape& s : linear_shapes()) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + name(s));
      const LinData d(s);
      const LinResults a = run_linear(d, k, Precision::bf16), e = run_linear(d, ref, Precision::fp32);
      const auto ax = abs_of(d.x), aw = abs_of(d.w), ag = abs_of(d.dy);
      std::vector<float> s_y(d.dy.size()), s_dx(d.x.size()), s_dw(d.w.size(), 0.0f);
      linear_forward(s_y.data(), ax.data(), aw.data(), nullptr, s.batch, s.k, s.n, ref);
      linear_backward(s_dx.data(), s_dw.data(), nullptr, ag.data(), ax.data(), aw.data(), s.batch,
                      s.k, s.n, ref);
      used = std::max(used, expect_within_bound(a.y, e.y, s_y, s.k, "forward"));
      used = std::max(used, expect_within_bound(a.dx, e.dx, s_dx, s.n, "input gradient"));
      used = std::max(used, expect_within_bound(a.dw, e.dw, s_dw, s.batch, "weight gradient"));
      EXPECT_EQ(a.db, e.db);  // fp32, the same order
    }
    std::printf("%s linear: largest error %.2f x 2^-7 sum|x||w|\n", isa_name(isa), used);
  }
}

TEST(Bf16Linear, DiffersFromFp32) {
  SKIP_WITHOUT_BF16();
  for (Isa isa : bf16_isas()) {
    const Table& k = table_for(isa);
    for (const LinShape& s : {LinShape{37, 39200, 50}, LinShape{40, 1024, 1024}}) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + name(s));
      const LinData d(s);
      const LinResults a = run_linear(d, k, Precision::bf16), f = run_linear(d, k, Precision::fp32);
      EXPECT_GT(count_different(a.y, f.y), a.y.size() / 2);
      EXPECT_GT(count_different(a.dx, f.dx), a.dx.size() / 2);
      EXPECT_GT(count_different(a.dw, f.dw), a.dw.size() / 2);
    }
  }
}

TEST(Bf16Linear, BitIdenticalFor1And2Threads) {
  SKIP_WITHOUT_BF16();
  for (Isa isa : bf16_isas()) {
    SCOPED_TRACE(isa_name(isa));
    const Table& k = table_for(isa);
    for (const LinShape& s : {LinShape{70, 1100, 50}, LinShape{97, 5000, 21}}) {
      const LinData d(s);
      LinResults one, two;
      {
        test::Threads limit(1);
        one = run_linear(d, k, Precision::bf16);
      }
      {
        test::Threads limit(2);
        two = run_linear(d, k, Precision::bf16);
      }
      EXPECT_EQ(one.y, two.y);
      EXPECT_EQ(one.dx, two.dx);
      EXPECT_EQ(one.dw, two.dw);
      EXPECT_EQ(one.db, two.db);
    }
  }
}

// ---- dispatch, refusal --------------------------------------------------------------------------

TEST(Bf16Dispatch, TablesPrecisionNamesAndRefusal) {
  EXPECT_EQ(parse_precision("fp32"), Precision::fp32);
  EXPECT_EQ(parse_precision("bf16"), Precision::bf16);
  EXPECT_THROW(parse_precision("fp16"), Error);
  EXPECT_STREQ(precision_name(Precision::bf16), "bf16");
  EXPECT_EQ(parse_isa("amx"), Isa::amx);
  EXPECT_EQ(parse_isa("avx512bf16"), Isa::avx512bf16);
  for (Isa isa : {Isa::reference, Isa::avx2, Isa::avx512}) {
    if (isa_supported(isa)) {
      EXPECT_FALSE(bf16_supported(table_for(isa))) << isa_name(isa);
    }
  }
  for (Isa isa : bf16_isas()) EXPECT_TRUE(bf16_supported(table_for(isa))) << isa_name(isa);
  // Without AMX the amx table cannot be forced.
  if (!isa_supported(Isa::amx)) {
    EXPECT_THROW(table_for(Isa::amx), Error);
  }
  // best_isa prefers a bf16 table where there is one; its fp32 entries are avx512's, so fp32
  // results do not change.
  if (isa_supported(Isa::avx512bf16)) {
    EXPECT_TRUE(bf16_supported(table_for(best_isa())));
    const Table &a = table_for(Isa::avx512), &b = table_for(best_isa());
    EXPECT_EQ(a.conv3x3_fwd, b.conv3x3_fwd);
    EXPECT_EQ(a.conv3x3_wgrad, b.conv3x3_wgrad);
    EXPECT_EQ(a.adam, b.adam);
    EXPECT_EQ(a.linear_fwd, b.linear_fwd);
    EXPECT_EQ(a.linear_bwd_input, b.linear_bwd_input);
    EXPECT_EQ(a.linear_bwd_weight, b.linear_bwd_weight);
    EXPECT_EQ(a.u8_to_centered, b.u8_to_centered);
    EXPECT_EQ(a.fma_peak, b.fma_peak);
  }

  // bf16 on a table without bf16 entries: a clear error naming the table, from every entry point.
  const Table& ref = table_for(Isa::reference);
  const Conv3x3Dims d = make_conv3x3_dims(5, 5, 2, 3, 1);
  std::vector<float> in(50, 0.1f), w(54, 0.1f), out(27), g(27, 0.1f), dw(54), db(3);
  std::vector<uint8_t> in8(50, 7);
  ConvWorkspace ws(d, 1);
  try {
    conv3x3_forward(out.data(), in.data(), w.data(), nullptr, d, 1, false, ref, Precision::bf16);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'reference'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bf16"), std::string::npos) << e.what();
  }
  EXPECT_THROW(conv3x3_forward_u8(out.data(), in8.data(), w.data(), nullptr, d, 1, false, ref,
                                  Precision::bf16), Error);
  EXPECT_THROW(conv3x3_backward_input(in.data(), g.data(), w.data(), d, 1, ws, ref, Precision::bf16),
               Error);
  EXPECT_THROW(conv3x3_backward_weight(dw.data(), db.data(), in.data(), g.data(), d, 1, ws, ref,
                                       Precision::bf16), Error);
  EXPECT_THROW(conv3x3_backward_weight_u8(dw.data(), db.data(), in8.data(), g.data(), d, 1, ws, ref,
                                          Precision::bf16), Error);
  EXPECT_THROW(linear_forward(out.data(), in.data(), w.data(), nullptr, 2, 5, 3, ref, Precision::bf16),
               Error);
  EXPECT_THROW(linear_backward(in.data(), dw.data(), nullptr, g.data(), in.data(), w.data(), 2, 5, 3,
                               ref, Precision::bf16), Error);
}

}  // namespace
}  // namespace hands::kernels

// ---- layers and agent ---------------------------------------------------------------------------

namespace hands::learn {
namespace {

namespace kn = hands::kernels;
using test::random_u8;
using test::random_vec;
using test::random_replay;

// Encoder (DrQ-v2 shapes) -> trunk -> MLP head, forward and backward in one precision.
struct Chain {
  ParamStore ps;
  Encoder enc;
  Trunk trunk;
  Mlp mlp;
  explicit Chain(const Encoder::Config& cfg)
      : enc(ps, cfg), trunk(ps, enc.out_dim(), 50), mlp(ps, 50, 256, 3) {
    ps.finalize();
    enc.init(ps, 5, 0);
    trunk.init(ps, 5, 10);
    mlp.init(ps, 5, 20);
    for (const auto& c : enc.convs()) {  // non-zero biases
      const auto b = random_vec(static_cast<size_t>(c.dims.cout), 31, 0.05f);
      std::copy(b.begin(), b.end(), ps.param(c.b));
    }
  }
  void set(kn::Precision p) {
    enc.set_precision(p);
    trunk.set_precision(p);
    mlp.set_precision(p);
  }
  // Returns (q, gradients).
  std::pair<std::vector<float>, std::vector<float>> run(const std::vector<uint8_t>& obs, int batch) {
    Encoder::Acts ea(enc, batch);
    Trunk::Acts ta(trunk, batch);
    Mlp::Acts ma(mlp, batch);
    const float* h = enc.forward(ps, ea, obs.data(), batch);
    const float* z = trunk.forward(ps, ta, h, batch);
    const float* q = mlp.forward(ps, ma, z, batch);
    std::vector<float> qc(q, q + static_cast<size_t>(batch) * 3);
    const auto dq = random_vec(qc.size(), 32);
    std::vector<float> dz(static_cast<size_t>(batch) * 50), dh(static_cast<size_t>(batch) * enc.out_dim());
    ps.zero_grad();
    mlp.backward(ps, ma, dq.data(), dz.data());
    trunk.backward(ps, ta, dz.data(), dh.data());
    enc.backward(ps, ea, dh.data());
    return {qc, std::vector<float>(ps.grads(), ps.grads() + ps.size())};
  }
};

// A bf16 chain against the same chain in fp32 (same parameters). Every product's operands round
// by <= 2^-8, so each layer's outputs move by <= ~2^-7 of sum |x||w| (see the top of this file),
// but through 4 convolutions, the trunk and 3 Linear layers, forward and back, on uniform-noise
// pixels with a batch of 3, the gradients are ill-conditioned: perturbing the fp32 chain's
// parameters alone by a random relative 2^-8 (what rounding them to bf16 does) already moves a
// block's gradient by ~5-20% (relative L2; measured when this test was written), mostly through
// ReLUs whose inputs are within the perturbation of zero. So the check is loose, and calibrated
// by that sensitivity: per parameter block, the relative L2 error of the bf16 gradient is
// <= 0.25 and <= 2 x the perturbed fp32 chain's + 0.01; the head's outputs are within 0.05 of
// their largest magnitude. A wrong bf16 kernel (a dropped pair, a shifted index) is off by O(1).
TEST(Bf16Layers, GradientsMatchFp32Layers) {
  if (!kn::bf16_supported(kn::table())) {
    GTEST_SKIP() << "the process kernel table '" << kn::table().name << "' has no bf16 kernels";
  }
  Chain c({84, 84, 9, 32, 4});
  EXPECT_EQ(c.enc.precision(), kn::Precision::fp32);
  const int batch = 3;
  const auto obs = random_u8(static_cast<size_t>(batch) * 84 * 84 * 9, 33);
  const auto f = c.run(obs, batch);
  // The fp32 chain's sensitivity: parameters times (1 + u), u uniform in +-2^-8.
  const std::vector<float> saved(c.ps.params(), c.ps.params() + c.ps.size());
  {
    Rng rng(9, 9);
    for (size_t i = 0; i < c.ps.size(); ++i) {
      c.ps.params()[i] *= 1.0f + (2.0f * rng.uniform() - 1.0f) * 0x1p-8f;
    }
  }
  const auto pf = c.run(obs, batch);
  std::copy(saved.begin(), saved.end(), c.ps.params());
  c.set(kn::Precision::bf16);
  EXPECT_EQ(c.enc.precision(), kn::Precision::bf16);
  EXPECT_EQ(c.trunk.precision(), kn::Precision::bf16);
  EXPECT_EQ(c.mlp.precision(), kn::Precision::bf16);
  const auto b = c.run(obs, batch);
  double qmax = 0;
  for (float v : f.first) qmax = std::max(qmax, static_cast<double>(std::fabs(v)));
  for (size_t i = 0; i < f.first.size(); ++i) EXPECT_NEAR(b.first[i], f.first[i], 0.05 * qmax) << i;
  EXPECT_NE(b.first, f.first);
  struct Block {
    std::string what;
    size_t off, n;
  };
  std::vector<Block> blocks;
  for (size_t i = 0; i < c.enc.convs().size(); ++i) {
    const auto& cv = c.enc.convs()[i];
    blocks.push_back({"conv" + std::to_string(i) + " w", cv.w, static_cast<size_t>(9) * cv.dims.cin * cv.dims.cout});
    blocks.push_back({"conv" + std::to_string(i) + " b", cv.b, static_cast<size_t>(cv.dims.cout)});
  }
  blocks.push_back({"trunk w", c.trunk.fc().w, static_cast<size_t>(c.trunk.in_dim()) * 50});
  blocks.push_back({"trunk gamma", c.trunk.gamma(), 50});
  for (int l = 0; l < 3; ++l) {
    const Linear& lin = c.mlp.layer(l);
    blocks.push_back({"mlp" + std::to_string(l) + " w", lin.w, static_cast<size_t>(lin.in) * lin.out});
    blocks.push_back({"mlp" + std::to_string(l) + " b", lin.b, static_cast<size_t>(lin.out)});
  }
  for (const Block& bl : blocks) {
    double g2 = 0, e2 = 0, p2 = 0;
    for (size_t i = bl.off; i < bl.off + bl.n; ++i) {
      const double g = f.second[i];
      g2 += g * g;
      e2 += (b.second[i] - g) * (b.second[i] - g);
      p2 += (pf.second[i] - g) * (pf.second[i] - g);
    }
    const double err = g2 > 0 ? std::sqrt(e2 / g2) : std::sqrt(e2);
    const double sens = g2 > 0 ? std::sqrt(p2 / g2) : std::sqrt(p2);
    EXPECT_LE(err, 0.25) << bl.what;
    EXPECT_LE(err, 2.0 * sens + 0.01) << bl.what;
    std::printf("bf16 layers %-12s relative L2 gradient error %.4f (fp32 with 2^-8-perturbed "
                "parameters: %.4f)\n", bl.what.c_str(), err, sens);
  }
}

// ---- the bf16 pipeline ----------------------------------------------------------------------

std::vector<float> widen(const std::vector<uint16_t>& v) {
  std::vector<float> out(v.size());
  for (size_t i = 0; i < v.size(); ++i) {
    const uint32_t bits = uint32_t{v[i]} << 16;
    std::memcpy(&out[i], &bits, 4);
  }
  return out;
}

std::vector<uint16_t> rounded(const std::vector<float>& v, const kn::Table& k) {
  using namespace hands::kernels;
  std::vector<uint16_t> out(v.size());
  k.to_bf16(out.data(), v.data(), v.size());
  return out;
}

// Every bf16-pipeline entry point against the fp32-in / fp32-out bf16 path on the same values,
// bit for bit (the same operands reach the same microkernels; the epilogue rounds as to_bf16):
// the DrQ-v2 shapes (conv1 84 -> 41 stride 2 uint8, conv2 41 -> 39) and ragged ones.
TEST(Bf16Pipeline, EntryPointsEqualTheFp32InterfaceBitForBit) {
  using namespace hands::kernels;
  SKIP_WITHOUT_BF16();
  struct Case {
    int ih, iw, cin, cout, stride, batch;
  };
  for (Isa isa : bf16_isas()) {
    const Table& k = table_for(isa);
    for (const Case& c : {Case{41, 41, 32, 32, 1, 2}, Case{84, 84, 9, 32, 2, 2},
                          Case{7, 11, 17, 33, 1, 3}, Case{9, 6, 8, 9, 1, 5},
                          Case{10, 13, 5, 20, 2, 3}}) {
      const Conv3x3Dims d = make_conv3x3_dims(c.ih, c.iw, c.cin, c.cout, c.stride);
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + std::to_string(c.ih) + "x" +
                   std::to_string(c.iw) + " " + std::to_string(c.cin) + "->" +
                   std::to_string(c.cout) + " s" + std::to_string(c.stride));
      const size_t ni = static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin;
      const size_t no = static_cast<size_t>(c.batch) * d.oh * d.ow * d.cout;
      const auto w = random_vec(static_cast<size_t>(9) * c.cin * c.cout, 41, 0.3f);
      const auto bias = random_vec(static_cast<size_t>(c.cout), 42, 0.1f);
      const auto dout = random_vec(no, 43);
      // A bf16 input with its read slack; x the same values in fp32.
      std::vector<uint16_t> in16 = rounded(random_vec(ni, 44), k);
      const std::vector<float> x = widen(in16);
      in16.resize(ni + conv3x3_bf16_slack(d), uint16_t{0x3f80});  // slack: finite (1.0)
      const auto u8 = random_u8(ni, 45);
      for (bool relu : {true, false}) {
        std::vector<float> want(no), got(no);
        conv3x3_forward(want.data(), x.data(), w.data(), bias.data(), d, c.batch, relu, k,
                        Precision::bf16);
        conv3x3_forward_from_bf16(got.data(), in16.data(), w.data(), bias.data(), d, c.batch,
                                  relu, k);
        EXPECT_EQ(got, want) << "from_bf16 relu " << relu;
        std::vector<uint16_t> got16(no);
        conv3x3_forward_bf16_to_bf16(got16.data(), in16.data(), w.data(), bias.data(), d,
                                     c.batch, relu, k);
        EXPECT_EQ(got16, rounded(want, k)) << "bf16_to_bf16 relu " << relu;
        conv3x3_forward_u8(want.data(), u8.data(), w.data(), bias.data(), d, c.batch, relu, k,
                           Precision::bf16);
        conv3x3_forward_u8_to_bf16(got16.data(), u8.data(), w.data(), bias.data(), d, c.batch,
                                   relu, k);
        EXPECT_EQ(got16, rounded(want, k)) << "u8_to_bf16 relu " << relu;
      }
      ConvWorkspace ws(d, c.batch);
      std::vector<float> want(w.size() + bias.size(), 0.5f), got = want;
      conv3x3_backward_weight(want.data(), want.data() + w.size(), x.data(), dout.data(), d,
                              c.batch, ws, k, Precision::bf16);
      conv3x3_backward_weight_from_bf16(got.data(), got.data() + w.size(), in16.data(),
                                        dout.data(), d, c.batch, ws, k);
      EXPECT_EQ(got, want) << "wgrad from bf16";
    }
  }
}

// relu_backward_bf16's mask is relu_backward's on the widened values: +0, -0, negatives,
// values below 2^-126 (bf16 subnormals), the largest finite and ragged tails.
TEST(Bf16Pipeline, ReluBackwardMaskEqualsFp32) {
  std::vector<uint16_t> y = {0x0000, 0x8000, 0x0001, 0x8001, 0x3f80, 0xbf80, 0x7f7f, 0xff7f,
                             0x0080, 0x4000, 0xc000, 0x007f, 0x3c00};
  for (int i = 0; i < 200; ++i) y.push_back(static_cast<uint16_t>((i * 2654435761u) >> 16));
  // Drop NaN / inf patterns (a ReLU output is finite).
  y.erase(std::remove_if(y.begin(), y.end(), [](uint16_t v) { return (v & 0x7f80) == 0x7f80; }), y.end());
  const std::vector<float> yf = widen(y);
  const auto dy = random_vec(y.size(), 46);
  for (size_t n : {y.size(), size_t{1}, size_t{3}, size_t{4}, size_t{5}}) {
    std::vector<float> want(n), got(n);
    kn::relu_backward(want.data(), dy.data(), yf.data(), n);
    kn::relu_backward_bf16(got.data(), dy.data(), y.data(), n);
    EXPECT_EQ(got, want) << n;
  }
  std::vector<float> inplace(dy.begin(), dy.end());
  kn::relu_backward_bf16(inplace.data(), inplace.data(), y.data(), y.size());
  std::vector<float> want(y.size());
  kn::relu_backward(want.data(), dy.data(), yf.data(), y.size());
  EXPECT_EQ(inplace, want);
}

// The encoder with the pipeline on (bf16 activations between its layers) gives the bits of the
// per-call path (every layer converting its fp32 input), forward and every gradient, on the
// DrQ-v2 sizes; and the pipeline is really taken (a16 used, the inner fp32 a[i] not written).
TEST(Bf16Pipeline, EncoderChainIsBitIdenticalToThePerCallPath) {
  if (!kn::bf16_supported(kn::table())) {
    GTEST_SKIP() << "the process kernel table '" << kn::table().name << "' has no bf16 kernels";
  }
  Chain c({84, 84, 9, 32, 4});
  c.set(kn::Precision::bf16);
  const int batch = 3;
  const auto obs = random_u8(static_cast<size_t>(batch) * 84 * 84 * 9, 47);
  const bool before = kn::bf16_pipeline();
  kn::set_bf16_pipeline(false);
  const auto old_path = c.run(obs, batch);
  kn::set_bf16_pipeline(true);
  const auto piped = c.run(obs, batch);
  kn::set_bf16_pipeline(before);
  EXPECT_EQ(piped.first, old_path.first);
  EXPECT_EQ(piped.second, old_path.second);
  {
    kn::set_bf16_pipeline(true);
    Encoder::Acts ea(c.enc, batch);
    std::fill(ea.a[1].begin(), ea.a[1].end(), 7.0f);
    c.enc.forward(c.ps, ea, obs.data(), batch);
    kn::set_bf16_pipeline(before);
    EXPECT_TRUE(ea.piped);
    ASSERT_EQ(ea.a16.size(), 3u);
    EXPECT_EQ(ea.a[1][0], 7.0f);  // the inner fp32 activation is not written
  }
}

AgentConfig tiny(const std::string& preset, kn::Precision p) {
  AgentConfig c;
  c.spec = agent_preset(preset, task_regularisers("button-press"));
  c.height = c.width = 24;
  c.feature_dim = 6;
  c.hidden = 40;
  c.filters = 8;
  c.batch = 7;
  c.max_act_batch = 4;
  c.seed = 3;
  c.precision = p;
  return c;
}

// Whole bf16 updates (every layer bf16, the target critic too) are bit-identical for 1 and 2
// threads, and differ from fp32 updates.
TEST(Bf16Agent, UpdatesAreIdenticalForOneAndTwoThreads) {
  if (!kn::bf16_supported(kn::table())) {
    GTEST_SKIP() << "the process kernel table '" << kn::table().name << "' has no bf16 kernels";
  }
  std::vector<float> params[3];
  for (int run = 0; run < 3; ++run) {
    test::Threads limit(run == 1 ? 2 : 1);
    const AgentConfig cfg = tiny("h+3+p+vib3", run == 2 ? kn::Precision::fp32 : kn::Precision::bf16);
    Agent agent(cfg);
    auto replay = random_replay(cfg, "hands_bf16_threads.bin");
    Rng rng(1, 1);
    for (int u = 0; u < 3; ++u) agent.update(*replay, rng, 100 + u, u);
    float actions[8];
    std::vector<const uint8_t*> frames(2 * 2 * 3, replay->stack_frame(0, 5, 0, 0));
    const float proprio[24] = {};
    agent.act(actions, frames.data(), proprio, 2, 10, true, 0);
    for (ParamStore* ps : agent.stores()) params[run].insert(params[run].end(), ps->params(), ps->params() + ps->size());
    params[run].insert(params[run].end(), actions, actions + 8);
  }
  EXPECT_EQ(params[0], params[1]);
  EXPECT_NE(params[0], params[2]);
}

// precision=bf16 on a kernel table without bf16 (a CPU without AVX512_BF16 / AMX, or
// HANDS_KERNELS=reference|avx2|avx512, as ctest's reference-path run does) is refused up front.
TEST(Bf16Agent, RefusedWithoutBf16Kernels) {
  const AgentConfig cfg = tiny("h+p", kn::Precision::bf16);
  if (kn::bf16_supported(kn::table())) {
    EXPECT_NO_THROW(Agent a(cfg));
    GTEST_SKIP() << "the process table '" << kn::table().name << "' has bf16: nothing to refuse";
  }
  try {
    Agent a(cfg);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("precision=bf16: this CPU", 0), 0u) << e.what();
  }
}

}  // namespace
}  // namespace hands::learn
