// The 3x3 convolution kernels: every SIMD variant against the scalar reference over shapes
// below, at and above the register tiles; the reference backward against a direct scatter;
// bit-identical results for 1 and 2 threads.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/error.hpp"
#include "core/threads.hpp"
#include "learn/kernels/kernels.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::kernels {
namespace {

using test::max_err;
using test::random_u8;
using test::random_vec;

struct Shape {
  int ih, iw, cin, cout, stride, batch;
};

std::string name(const Shape& s) {
  return std::to_string(s.ih) + "x" + std::to_string(s.iw) + "x" + std::to_string(s.cin) + "->" +
         std::to_string(s.cout) + " s" + std::to_string(s.stride) + " b" + std::to_string(s.batch);
}

// Output widths 1..14+ cover below / at / above the AVX2 (6) and AVX-512 (12) pixel tiles;
// channel counts cover ragged, single-vector and >32 output-channel blocks.
std::vector<Shape> shapes() {
  std::vector<Shape> out = {
      {3, 3, 1, 1, 1, 1},    {5, 7, 3, 5, 1, 2},    {9, 9, 9, 32, 2, 1},   {6, 14, 32, 32, 1, 2},
      {5, 15, 32, 32, 1, 1}, {7, 29, 9, 32, 2, 3},  {6, 40, 7, 33, 1, 1},  {8, 8, 32, 48, 1, 2},
      {13, 17, 5, 17, 2, 1}, {4, 10, 13, 16, 1, 1}, {10, 27, 32, 32, 2, 1}, {5, 30, 32, 64, 1, 1},
  };
  for (int iw = 3; iw <= 30; ++iw) out.push_back({4, iw, 3, 8, iw % 2 + 1, 1});
  return out;
}

struct Data {
  Conv3x3Dims d;
  int batch;
  std::vector<float> in, w, b, dout;
  std::vector<uint8_t> in8;
  explicit Data(const Shape& s)
      : d(make_conv3x3_dims(s.ih, s.iw, s.cin, s.cout, s.stride)), batch(s.batch) {
    const size_t ni = static_cast<size_t>(s.batch) * s.ih * s.iw * s.cin;
    in = random_vec(ni, 1);
    in8 = random_u8(ni, 2);
    w = random_vec(static_cast<size_t>(9) * s.cin * s.cout, 3, 0.3f);
    b = random_vec(static_cast<size_t>(s.cout), 4);
    dout = random_vec(static_cast<size_t>(s.batch) * d.oh * d.ow * d.cout, 5);
  }
  size_t out_size() const { return static_cast<size_t>(batch) * d.oh * d.ow * d.cout; }
};

struct Results {
  std::vector<float> fwd, fwd_nobias, fwd8, din, dw, db, dw8, db8;
};

Results run_all(const Data& x, const Table& k) {
  Results r;
  const Conv3x3Dims& d = x.d;
  ConvWorkspace ws(d, x.batch);
  r.fwd.assign(x.out_size(), 0.0f);
  r.fwd_nobias.assign(x.out_size(), 0.0f);
  r.fwd8.assign(x.out_size(), 0.0f);
  conv3x3_forward(r.fwd.data(), x.in.data(), x.w.data(), x.b.data(), d, x.batch, true, k);
  conv3x3_forward(r.fwd_nobias.data(), x.in.data(), x.w.data(), nullptr, d, x.batch, false, k);
  conv3x3_forward_u8(r.fwd8.data(), x.in8.data(), x.w.data(), x.b.data(), d, x.batch, false, k);
  r.din.assign(x.in.size(), 0.0f);
  conv3x3_backward_input(r.din.data(), x.dout.data(), x.w.data(), d, x.batch, ws, k);
  r.dw.assign(x.w.size(), 0.5f);  // accumulation: starts non-zero on purpose
  r.db.assign(x.b.size(), 0.25f);
  conv3x3_backward_weight(r.dw.data(), r.db.data(), x.in.data(), x.dout.data(), d, x.batch, ws, k);
  r.dw8.assign(x.w.size(), 0.0f);
  r.db8.assign(x.b.size(), 0.0f);
  conv3x3_backward_weight_u8(r.dw8.data(), r.db8.data(), x.in8.data(), x.dout.data(), d, x.batch,
                             ws, k);
  return r;
}

TEST(Conv3x3, SimdMatchesReference) {
  const Table& ref = table_for(Isa::reference);
  for (Isa isa : test::simd_isas()) {
    const Table& k = table_for(isa);
    for (const Shape& s : shapes()) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + name(s));
      const Data x(s);
      const Results a = run_all(x, k), e = run_all(x, ref);
      // fp32 sums of up to 9 * 32 products in a different order.
      EXPECT_LE(max_err(a.fwd, e.fwd, 1e-5, 1e-5), 1.0);
      EXPECT_LE(max_err(a.fwd_nobias, e.fwd_nobias, 1e-5, 1e-5), 1.0);
      EXPECT_LE(max_err(a.fwd8, e.fwd8, 1e-5, 1e-5), 1.0);
      EXPECT_LE(max_err(a.din, e.din, 1e-5, 1e-5), 1.0);
      EXPECT_LE(max_err(a.dw, e.dw, 1e-4, 1e-5), 1.0);
      EXPECT_LE(max_err(a.db, e.db, 1e-4, 1e-5), 1.0);
      EXPECT_LE(max_err(a.dw8, e.dw8, 1e-4, 1e-5), 1.0);
      EXPECT_LE(max_err(a.db8, e.db8, 1e-4, 1e-5), 1.0);
    }
  }
}

// The bf16 convolutions are tested in test_bf16.cpp.

// The reference backward against the definition written as a scatter in double precision.
TEST(Conv3x3, ReferenceBackwardMatchesScatter) {
  const Table& ref = table_for(Isa::reference);
  for (const Shape& s : shapes()) {
    SCOPED_TRACE(name(s));
    const Data x(s);
    const Conv3x3Dims& d = x.d;
    const Results r = run_all(x, ref);
    std::vector<double> din(x.in.size(), 0.0), dw(x.w.size(), 0.5), db(x.b.size(), 0.25);
    std::vector<double> fwd(x.out_size(), 0.0);
    for (int b = 0; b < x.batch; ++b) {
      for (int oy = 0; oy < d.oh; ++oy) {
        for (int ox = 0; ox < d.ow; ++ox) {
          for (int co = 0; co < d.cout; ++co) {
            const size_t o = ((static_cast<size_t>(b) * d.oh + oy) * d.ow + ox) * d.cout + co;
            const double g = x.dout[o];
            db[co] += g;
            fwd[o] = x.b[co];
            for (int ky = 0; ky < 3; ++ky) {
              for (int kx = 0; kx < 3; ++kx) {
                for (int ci = 0; ci < d.cin; ++ci) {
                  const size_t i = ((static_cast<size_t>(b) * d.ih + oy * d.stride + ky) * d.iw +
                                    ox * d.stride + kx) * d.cin + ci;
                  const size_t wi = ((static_cast<size_t>(ky) * 3 + kx) * d.cin + ci) * d.cout + co;
                  din[i] += g * x.w[wi];
                  dw[wi] += g * x.in[i];
                  fwd[o] += static_cast<double>(x.in[i]) * x.w[wi];
                }
              }
            }
          }
        }
      }
    }
    auto to_f = [](const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); };
    std::vector<float> fwd_nobias = to_f(fwd), fwd_relu = to_f(fwd);
    for (size_t o = 0; o < fwd.size(); ++o) {
      fwd_nobias[o] -= x.b[o % d.cout];
      fwd_relu[o] = fwd_relu[o] > 0.0f ? fwd_relu[o] : 0.0f;
    }
    EXPECT_LE(max_err(r.fwd, fwd_relu, 1e-5, 1e-5), 1.0);
    EXPECT_LE(max_err(r.fwd_nobias, fwd_nobias, 1e-5, 1e-5), 1.0);
    EXPECT_LE(max_err(r.din, to_f(din), 1e-5, 1e-5), 1.0);
    EXPECT_LE(max_err(r.dw, to_f(dw), 1e-4, 1e-5), 1.0);
    EXPECT_LE(max_err(r.db, to_f(db), 1e-4, 1e-5), 1.0);
  }
}

// u8 input equals the float path on x / 255 - 0.5.
TEST(Conv3x3, U8InputIsNormalised) {
  const Shape s{11, 13, 9, 32, 2, 2};
  const Data x(s);
  Data y = x;  // same weights and dout; float pixels normalised by hand
  for (size_t i = 0; i < x.in8.size(); ++i) y.in[i] = static_cast<float>(x.in8[i]) / 255.0f - 0.5f;
  const Results a = run_all(x, table());
  std::vector<float> f(x.out_size());
  conv3x3_forward(f.data(), y.in.data(), x.w.data(), x.b.data(), x.d, x.batch, false);
  EXPECT_EQ(a.fwd8, f);
  std::vector<float> dw(x.w.size(), 0.0f), db(x.b.size(), 0.0f);
  ConvWorkspace ws(x.d, x.batch);
  conv3x3_backward_weight(dw.data(), db.data(), y.in.data(), x.dout.data(), x.d, x.batch, ws);
  EXPECT_EQ(a.dw8, dw);
  EXPECT_EQ(a.db8, db);
}

// Weight-gradient partials use a fixed chunking, so the result is bit-identical for any thread
// count; the forward / input gradient never reduce across tasks.
TEST(Conv3x3, BitIdenticalFor1And2Threads) {
  for (Isa isa : {Isa::reference, best_isa()}) {
    const Table& k = table_for(isa);
    const Data x(Shape{12, 20, 32, 32, 1, 9});
    Results one, two;
    {
      test::Threads limit(1);
      one = run_all(x, k);
    }
    {
      test::Threads limit(2);
      two = run_all(x, k);
    }
    EXPECT_EQ(one.fwd, two.fwd);
    EXPECT_EQ(one.din, two.din);
    EXPECT_EQ(one.dw, two.dw);
    EXPECT_EQ(one.db, two.db);
    EXPECT_EQ(one.dw8, two.dw8);
  }
}

TEST(Conv3x3, RejectsBadShapes) {
  EXPECT_THROW(make_conv3x3_dims(2, 5, 1, 1, 1), Error);
  EXPECT_THROW(make_conv3x3_dims(5, 5, 1, 1, 3), Error);
  EXPECT_THROW(make_conv3x3_dims(5, 5, 0, 1, 1), Error);
  const Conv3x3Dims d = make_conv3x3_dims(84, 84, 9, 32, 2);
  EXPECT_EQ(d.oh, 41);
  EXPECT_EQ(make_conv3x3_dims(41, 41, 32, 32, 1).oh, 39);
  Conv3x3Dims bad = d;
  bad.oh = 40;
  std::vector<float> out(41 * 41 * 32), w(9 * 9 * 32);
  std::vector<uint8_t> in(84 * 84 * 9);
  EXPECT_THROW(conv3x3_forward_u8(out.data(), in.data(), w.data(), nullptr, bad, 1, true), Error);
  EXPECT_THROW(conv3x3_forward_u8(out.data(), in.data(), w.data(), nullptr, d, 0, true), Error);
}

}  // namespace
}  // namespace hands::kernels
