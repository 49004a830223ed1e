// Winograd F(2x2, 3x3) and F(4x4, 3x3) convolutions: every kernel (the scalar reference twin and
// each SIMD table this CPU runs) against a direct convolution in fp64, within the error bound
// stated in winograd.hpp / README (computed here from the transform matrices); the adjoint
// identities between forward, input gradient and weight gradient; bit-identical results for 1
// and 2 threads; the algorithm switch.
//
// The bound. For one output y_ij of a tile (i, j < m) and one channel pair, Winograd computes
//   y_ij = sum_xi AT[i][xi1] AT[j][xi2] (G g G^T)[xi] (B^T d B)[xi],
// and with K_i(k, p) = sum_xi |AT[i][xi]| |G[xi][k]| |BT[xi][p]| the same expression in absolute
// values is S_ij = sum_{k,l,p,q} K_i(k, p) K_j(l, q) |g_kl| |d_pq| (summed over input channels).
// Every stage rounds at most n_s times along any term (fl(a + b) = (a + b)(1 + e), |e| <= u =
// 2^-24), so to first order (standard componentwise analysis of a product chain)
//   |y^ - y| <= gamma_n S,  gamma_n = n u / (1 - n u),
//   n = 1 (u = G g G^T in fp64, rounded once) + 2 alpha (B^T d B, <= alpha terms per pass)
//       + (C + 1) (the GEMM over C channels) + 2 alpha (A^T M A) + 1 (bias),
// and the weight gradient sum_tiles (B^T d B) (.) (A dY A^T) mapped back by G^T . G in fp64:
//   n = 2 alpha + 2 m + 16 T (a chunk of 16 samples of T tiles) + (chunks - 1) + 2.
// Since sum_p K_i(k, p) <= kappa, S <= kappa^2 sum_ci ||g_ci||_1 max_tile |d_ci|: the bound has the
// form c u sum |x| |w| with c = n kappa^2 (kappa: 4 for F(2x2), 88/3 = 29.3 for F(4x4), printed
// below), which is why the error grows with the tile and with the input range.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/threads.hpp"
#include "learn/kernels/bf16_scalar.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/kernels/winograd.hpp"
#include "learn/nn/layers.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::kernels {
namespace {

using test::random_vec;

constexpr double kU = 1.0 / 16777216.0;  // 2^-24

double gamma(int n) { return n * kU / (1.0 - n * kU); }

// K_i(k, p) of one transform, and kappa = max_{i,k} sum_p K_i(k, p).
struct Kmat {
  int m = 0, a = 0;
  std::vector<double> k;  // (m, 3, a)
  double at(int i, int kk, int p) const { return k[(static_cast<size_t>(i) * 3 + kk) * a + p]; }
  double kappa() const {
    double best = 0.0;
    for (int i = 0; i < m; ++i) {
      for (int kk = 0; kk < 3; ++kk) {
        double s = 0.0;
        for (int p = 0; p < a; ++p) s += at(i, kk, p);
        best = std::max(best, s);
      }
    }
    return best;
  }
};

template <class F>
Kmat kmat() {
  Kmat r;
  r.m = F::m;
  r.a = F::a;
  r.k.assign(static_cast<size_t>(F::m) * 3 * F::a, 0.0);
  for (int i = 0; i < F::m; ++i) {
    for (int kk = 0; kk < 3; ++kk) {
      for (int p = 0; p < F::a; ++p) {
        double s = 0.0;
        for (int xi = 0; xi < F::a; ++xi) {
          s += std::fabs(F::AT[i][xi]) * std::fabs(F::G[xi][kk]) * std::fabs(F::BT[xi][p]);
        }
        r.k[(static_cast<size_t>(i) * 3 + kk) * F::a + p] = s;
      }
    }
  }
  return r;
}

const Kmat& kmat_for(int m) {
  static const Kmat k2 = kmat<wino::F2>(), k4 = kmat<wino::F4>();
  return m == 2 ? k2 : k4;
}

ConvAlgo algo_for(int m) { return m == 2 ? ConvAlgo::winograd2 : ConvAlgo::winograd4; }

// One image x (H, W, C) zero-padded by `pad`, as the Winograd tiles of size m see it:
// X[(i, j)][(k, l)][c] = sum_{p,q} K_i(k, p) K_j(l, q) |x(y0 + p, x0 + q, c)| for the tile at
// (y0, x0) (in padded coordinates minus pad).
void tile_abs(std::vector<double>& X, const Kmat& K, const float* x, int h, int w, int c, int y0,
              int x0) {
  const int m = K.m, a = K.a;
  std::vector<double> r(static_cast<size_t>(m) * 3 * a * c, 0.0);  // (i, k, q, c)
  for (int i = 0; i < m; ++i) {
    for (int kk = 0; kk < 3; ++kk) {
      for (int q = 0; q < a; ++q) {
        double* rr = &r[((static_cast<size_t>(i) * 3 + kk) * a + q) * c];
        for (int p = 0; p < a; ++p) {
          const int y = y0 + p, xx = x0 + q;
          if (y < 0 || y >= h || xx < 0 || xx >= w) continue;
          const double kv = K.at(i, kk, p);
          const float* px = x + (static_cast<size_t>(y) * w + xx) * c;
          for (int ci = 0; ci < c; ++ci) rr[ci] += kv * std::fabs(px[ci]);
        }
      }
    }
  }
  X.assign(static_cast<size_t>(m) * m * 9 * c, 0.0);
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < m; ++j) {
      for (int kk = 0; kk < 3; ++kk) {
        for (int l = 0; l < 3; ++l) {
          double* xo = &X[((static_cast<size_t>(i) * m + j) * 9 + kk * 3 + l) * c];
          for (int q = 0; q < a; ++q) {
            const double kv = K.at(j, l, q);
            const double* rr = &r[((static_cast<size_t>(i) * 3 + kk) * a + q) * c];
            for (int ci = 0; ci < c; ++ci) xo[ci] += kv * rr[ci];
          }
        }
      }
    }
  }
}

// The exact (fp64) valid correlation of x (B, H, W, C) padded by `pad` with w (3, 3, C, Cout) +
// bias, and per output the absolute-value sum S of the Winograd F(m) expression (+ |bias|).
void exact_forward(std::vector<double>& y, std::vector<double>& s, const float* x, int batch,
                   int h, int w, int c, int pad, const float* wt, int cout, const float* bias,
                   int m) {
  const Kmat& K = kmat_for(m);
  const int oh = h + 2 * pad - 2, ow = w + 2 * pad - 2;
  y.assign(static_cast<size_t>(batch) * oh * ow * cout, 0.0);
  s.assign(y.size(), 0.0);
  std::vector<double> X;
  for (int b = 0; b < batch; ++b) {
    const float* xb = x + static_cast<size_t>(b) * h * w * c;
    for (int ty = 0; ty * m < oh; ++ty) {
      for (int tx = 0; tx * m < ow; ++tx) {
        tile_abs(X, K, xb, h, w, c, ty * m - pad, tx * m - pad);
        for (int i = 0; i < m && ty * m + i < oh; ++i) {
          for (int j = 0; j < m && tx * m + j < ow; ++j) {
            const int oy = ty * m + i, ox = tx * m + j;
            double* yo = &y[((static_cast<size_t>(b) * oh + oy) * ow + ox) * cout];
            double* so = &s[((static_cast<size_t>(b) * oh + oy) * ow + ox) * cout];
            for (int co = 0; co < cout; ++co) {
              yo[co] = bias ? bias[co] : 0.0;
              so[co] = bias ? std::fabs(bias[co]) : 0.0;
            }
            for (int kk = 0; kk < 3; ++kk) {
              for (int l = 0; l < 3; ++l) {
                const int iy = oy + kk - pad, ix = ox + l - pad;
                const bool in = iy >= 0 && iy < h && ix >= 0 && ix < w;
                const double* xa = &X[((static_cast<size_t>(i) * m + j) * 9 + kk * 3 + l) * c];
                for (int ci = 0; ci < c; ++ci) {
                  const float* wr = wt + ((static_cast<size_t>(kk) * 3 + l) * c + ci) * cout;
                  const double xv = in ? xb[(static_cast<size_t>(iy) * w + ix) * c + ci] : 0.0;
                  for (int co = 0; co < cout; ++co) {
                    yo[co] += xv * wr[co];
                    so[co] += xa[ci] * std::fabs(wr[co]);
                  }
                }
              }
            }
          }
        }
      }
    }
  }
}

// The flipped, transposed kernel (3, 3, Cout, Cin) whose correlation with dout padded by 2 is
// the input gradient.
std::vector<float> flip_transpose(const std::vector<float>& w, int cin, int cout) {
  std::vector<float> wt(w.size());
  for (int k = 0; k < 9; ++k) {
    for (int ci = 0; ci < cin; ++ci) {
      for (int co = 0; co < cout; ++co) {
        wt[(static_cast<size_t>(k) * cout + co) * cin + ci] =
            w[(static_cast<size_t>(8 - k) * cin + ci) * cout + co];
      }
    }
  }
  return wt;
}

struct Shape {
  int ih, iw, cin, cout, batch;
};

std::string name(const Shape& s) {
  return std::to_string(s.ih) + "x" + std::to_string(s.iw) + "x" + std::to_string(s.cin) + "->" +
         std::to_string(s.cout) + " b" + std::to_string(s.batch);
}

// The DrQ-v2 layers (41 -> 39 -> 37 -> 35, 32 channels) and ragged ones: odd sizes, sizes
// below one tile, every width residue mod 4, channels below / above a vector, batch 1 and 3,
// and 17 / 40 samples (several weight-gradient chunks).
std::vector<Shape> shapes() {
  std::vector<Shape> out = {{41, 41, 32, 32, 3}, {39, 39, 32, 32, 1}, {37, 37, 32, 32, 3},
                            {3, 3, 1, 1, 1},     {5, 7, 3, 5, 3},     {6, 9, 32, 32, 1},
                            {4, 10, 13, 16, 3},  {8, 8, 32, 48, 1},   {7, 11, 17, 33, 17},
                            {9, 6, 8, 9, 40}};
  for (int iw = 3; iw <= 12; ++iw) out.push_back({5 + iw % 3, iw, 5, 7, 1});
  return out;
}

struct Data {
  Conv3x3Dims d;
  int batch;
  std::vector<float> in, w, b, dout;
  explicit Data(const Shape& s)
      : d(make_conv3x3_dims(s.ih, s.iw, s.cin, s.cout, 1)), batch(s.batch) {
    in = random_vec(static_cast<size_t>(s.batch) * s.ih * s.iw * s.cin, 11);
    w = random_vec(static_cast<size_t>(9) * s.cin * s.cout, 12, 0.3f);
    b = random_vec(static_cast<size_t>(s.cout), 13);
    dout = random_vec(static_cast<size_t>(s.batch) * d.oh * d.ow * d.cout, 14);
  }
};

std::vector<const Table*> tables() {
  std::vector<const Table*> out = {&table_for(Isa::reference)};
  for (Isa isa : test::simd_isas()) out.push_back(&table_for(isa));
  return out;
}

// Max over elements of |got - want| / bound (<= 1 passes); also NaN-safe.
double worst_ratio(const std::vector<float>& got, const std::vector<double>& want,
                   const std::vector<double>& bound) {
  double worst = 0.0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double e = std::fabs(got[i] - want[i]) / bound[i];
    if (!(e <= worst)) worst = e;
  }
  return worst;
}

int alpha(int m) { return m + 2; }

// Relative RMS error of a against the exact e.
double rel_rms(const std::vector<float>& a, const std::vector<double>& e) {
  double se = 0.0, sv = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    se += (a[i] - e[i]) * (a[i] - e[i]);
    sv += e[i] * e[i];
  }
  return std::sqrt(se / sv);
}

TEST(Winograd, TransformConstants) {
  // kappa from the matrices; the README and the header comment quote these.
  EXPECT_NEAR(kmat_for(2).kappa(), 4.0, 1e-9);
  EXPECT_NEAR(kmat_for(4).kappa(), 88.0 / 3.0, 1e-9);
  std::printf("kappa F(2x2,3x3) = %.4f, F(4x4,3x3) = %.4f\n", kmat_for(2).kappa(),
              kmat_for(4).kappa());
  // The transforms are exact on polynomials: the K-weighted sums include the direct terms
  // (K_i(k, i + k) >= 1), so S >= sum |x| |w| of the direct convolution.
  for (int m : {2, 4}) {
    for (int i = 0; i < m; ++i) {
      for (int k = 0; k < 3; ++k) EXPECT_GE(kmat_for(m).at(i, k, i + k), 1.0 - 1e-12);
    }
  }
}

TEST(Winograd, ForwardWithinBound) {
  for (const Table* k : tables()) {
    for (int m : {2, 4}) {
      double worst = 0.0;
      for (const Shape& s : shapes()) {
        SCOPED_TRACE(std::string(k->name) + " F" + std::to_string(m) + " " + name(s));
        const Data x(s);
        std::vector<double> y, sabs;
        exact_forward(y, sabs, x.in.data(), x.batch, s.ih, s.iw, s.cin, 0, x.w.data(), s.cout,
                      x.b.data(), m);
        const double g = gamma(s.cin + 4 * alpha(m) + 3);
        std::vector<double> bound(sabs.size()), yr(y.size());
        for (size_t i = 0; i < y.size(); ++i) {
          bound[i] = g * sabs[i];
          yr[i] = y[i] > 0.0 ? y[i] : 0.0;
        }
        std::vector<float> out(y.size(), -7.0f), out_lin(y.size(), -7.0f);
        conv3x3_forward(out.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true, *k,
                        Precision::fp32, algo_for(m));
        conv3x3_forward(out_lin.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, false,
                        *k, Precision::fp32, algo_for(m));
        const double r = worst_ratio(out, yr, bound), rl = worst_ratio(out_lin, y, bound);
        EXPECT_LE(r, 1.0);
        EXPECT_LE(rl, 1.0);
        worst = std::max({worst, r, rl});
      }
      std::printf("%s F(%dx%d) forward: worst |err| / bound = %.3g\n", k->name, m, m, worst);
    }
  }
}

// Every shape's Winograd F(m) input gradient on table k in precision p against the exact one,
// within (term + gamma_n) S with n = Cout + 4 alpha + 2 (term: 0 in fp32, the bf16 rounding of
// the transformed operands in bf16, whose gamma is doubled for the cross terms); prints and
// returns the worst |err| / bound.
double input_gradient_worst(const Table& k, int m, Precision p, double term) {
  double worst = 0.0;
  for (const Shape& s : shapes()) {
    SCOPED_TRACE(std::string(k.name) + " F" + std::to_string(m) + " " + name(s));
    const Data x(s);
    const std::vector<float> wt = flip_transpose(x.w, s.cin, s.cout);
    std::vector<double> y, sabs;
    exact_forward(y, sabs, x.dout.data(), x.batch, x.d.oh, x.d.ow, s.cout, 2, wt.data(), s.cin,
                  nullptr, m);
    const int n = s.cout + 4 * alpha(m) + 2;
    const double g = term + (p == Precision::bf16 ? 2 : 1) * gamma(n);
    std::vector<double> bound(sabs.size());
    for (size_t i = 0; i < y.size(); ++i) bound[i] = g * sabs[i];
    ConvWorkspace ws(x.d, x.batch);
    std::vector<float> din(x.in.size(), -7.0f);
    conv3x3_backward_input(din.data(), x.dout.data(), x.w.data(), x.d, x.batch, ws, k, p,
                           algo_for(m));
    const double r = worst_ratio(din, y, bound);
    EXPECT_LE(r, 1.0);
    worst = std::max(worst, r);
  }
  std::printf("%s %s F(%dx%d) input gradient: worst |err| / bound = %.3g\n", k.name,
              precision_name(p), m, m, worst);
  return worst;
}

TEST(Winograd, InputGradientWithinBound) {
  for (const Table* k : tables()) {
    for (int m : {2, 4}) input_gradient_worst(*k, m, Precision::fp32, 0.0);
  }
}

TEST(Winograd, WeightGradientWithinBound) {
  for (const Table* k : tables()) {
    for (int m : {2, 4}) {
      double worst = 0.0;
      for (const Shape& s : shapes()) {
        SCOPED_TRACE(std::string(k->name) + " F" + std::to_string(m) + " " + name(s));
        const Data x(s);
        const Conv3x3Dims& d = x.d;
        const Kmat& K = kmat_for(m);
        const size_t nw = x.w.size();
        // dw and db accumulate: start non-zero on purpose.
        std::vector<double> want(nw, 0.5), sabs(nw, 0.5), dbw(s.cout, 0.25), dbs(s.cout, 0.25);
        std::vector<double> X;
        for (int b = 0; b < x.batch; ++b) {
          const float* xb = x.in.data() + static_cast<size_t>(b) * s.ih * s.iw * s.cin;
          const float* gb = x.dout.data() + static_cast<size_t>(b) * d.oh * d.ow * d.cout;
          for (int ty = 0; ty * m < d.oh; ++ty) {
            for (int tx = 0; tx * m < d.ow; ++tx) {
              tile_abs(X, K, xb, s.ih, s.iw, s.cin, ty * m, tx * m);
              for (int i = 0; i < m && ty * m + i < d.oh; ++i) {
                for (int j = 0; j < m && tx * m + j < d.ow; ++j) {
                  const int oy = ty * m + i, ox = tx * m + j;
                  const float* g = gb + (static_cast<size_t>(oy) * d.ow + ox) * d.cout;
                  for (int co = 0; co < s.cout; ++co) {
                    dbw[co] += g[co];
                    dbs[co] += std::fabs(g[co]);
                  }
                  for (int kk = 0; kk < 9; ++kk) {
                    const float* px =
                        xb + (static_cast<size_t>(oy + kk / 3) * s.iw + ox + kk % 3) * s.cin;
                    const double* xa = &X[((static_cast<size_t>(i) * m + j) * 9 + kk) * s.cin];
                    for (int ci = 0; ci < s.cin; ++ci) {
                      double* wo = &want[(static_cast<size_t>(kk) * s.cin + ci) * s.cout];
                      double* so = &sabs[(static_cast<size_t>(kk) * s.cin + ci) * s.cout];
                      for (int co = 0; co < s.cout; ++co) {
                        wo[co] += static_cast<double>(px[ci]) * g[co];
                        so[co] += xa[ci] * std::fabs(g[co]);
                      }
                    }
                  }
                }
              }
            }
          }
        }
        const int tiles = ((d.oh + m - 1) / m) * ((d.ow + m - 1) / m);
        const int chunks = (x.batch + kWinoWgradChunk - 1) / kWinoWgradChunk;
        const double g = gamma(2 * alpha(m) + 2 * m + kWinoWgradChunk * tiles + chunks + 1);
        // db is a plain fp32 sum of B * OH * OW values per channel (+ the chunk sum).
        const double gb = gamma(x.batch * d.oh * d.ow + chunks + 1);
        std::vector<double> bound(nw), bbound(s.cout);
        for (size_t i = 0; i < nw; ++i) bound[i] = g * sabs[i];
        for (int co = 0; co < s.cout; ++co) bbound[co] = gb * dbs[co];
        ConvWorkspace ws(d, x.batch);
        std::vector<float> dw(nw, 0.5f), db(s.cout, 0.25f);
        conv3x3_backward_weight(dw.data(), db.data(), x.in.data(), x.dout.data(), d, x.batch, ws,
                                *k, Precision::fp32, algo_for(m));
        const double r = worst_ratio(dw, want, bound);
        EXPECT_LE(r, 1.0);
        EXPECT_LE(worst_ratio(db, dbw, bbound), 1.0);
        worst = std::max(worst, r);
      }
      std::printf("%s F(%dx%d) weight gradient: worst |err| / bound = %.3g\n", k->name, m, m,
                  worst);
    }
  }
}

// <conv(x; w), g> = <x, conv_x^T(g)> = <w, conv_w^T(x, g)>: three numbers from the three
// kernels that are equal in exact arithmetic; they differ by at most the sum of their bounds
// (sum |g| gamma S, etc.), which for these sizes is ~1e-6 relative.
TEST(Winograd, AdjointIdentities) {
  for (const Table* k : tables()) {
    for (int m : {2, 4}) {
      for (const Shape& s : {Shape{41, 41, 32, 32, 2}, Shape{7, 11, 17, 33, 3}, Shape{5, 5, 3, 4, 1}}) {
        SCOPED_TRACE(std::string(k->name) + " F" + std::to_string(m) + " " + name(s));
        const Data x(s);
        const Conv3x3Dims& d = x.d;
        ConvWorkspace ws(d, x.batch);
        std::vector<float> y(x.dout.size()), din(x.in.size()), dw(x.w.size(), 0.0f);
        conv3x3_forward(y.data(), x.in.data(), x.w.data(), nullptr, d, x.batch, false, *k,
                        Precision::fp32, algo_for(m));
        conv3x3_backward_input(din.data(), x.dout.data(), x.w.data(), d, x.batch, ws, *k,
                               Precision::fp32, algo_for(m));
        conv3x3_backward_weight(dw.data(), nullptr, x.in.data(), x.dout.data(), d, x.batch, ws, *k,
                                Precision::fp32, algo_for(m));
        double a = 0.0, b = 0.0, c = 0.0, tol = 0.0;
        std::vector<double> ye, sy, de, sd;
        exact_forward(ye, sy, x.in.data(), x.batch, s.ih, s.iw, s.cin, 0, x.w.data(), s.cout,
                      nullptr, m);
        const std::vector<float> wt = flip_transpose(x.w, s.cin, s.cout);
        exact_forward(de, sd, x.dout.data(), x.batch, d.oh, d.ow, s.cout, 2, wt.data(), s.cin,
                      nullptr, m);
        for (size_t i = 0; i < y.size(); ++i) {
          a += static_cast<double>(y[i]) * x.dout[i];
          tol += gamma(s.cin + 4 * alpha(m) + 3) * sy[i] * std::fabs(x.dout[i]);
        }
        for (size_t i = 0; i < din.size(); ++i) {
          b += static_cast<double>(din[i]) * x.in[i];
          tol += gamma(s.cout + 4 * alpha(m) + 2) * sd[i] * std::fabs(x.in[i]);
        }
        for (size_t i = 0; i < dw.size(); ++i) c += static_cast<double>(dw[i]) * x.w[i];
        EXPECT_LE(std::fabs(a - b), tol) << a << " vs " << b;
        // The weight-gradient side's own bound is looser; the forward's covers it here by 10x.
        EXPECT_LE(std::fabs(a - c), 10.0 * tol) << a << " vs " << c;
      }
    }
  }
}

// How much larger Winograd's error is than the direct kernels' in practice, on the golden
// test's encoder (24 x 24 input: 11 -> 9 -> 7 -> 5) and the DrQ-v2 sizes: RMS error against
// fp64 over all outputs of the forward, input gradient and weight gradient, direct vs F(2x2) vs
// F(4x4) on this machine's best table. test_golden.cpp scales its gradient tolerance for
// winograd4 by this factor and relies on F(4x4)'s error being at most that many times direct's
// here; F(2x2) (32-term sums instead of 288) is more accurate than direct and keeps the direct
// tolerance.
constexpr double kGoldenWino4Factor = 5.0;  // measured: at most 4.3 (input gradient, 9 x 9)

// Relative RMS errors against fp64 of the forward (err[a][0]) and the input gradient (err[a][1])
// of x on table k in precision p, for a = direct, F(2x2), F(4x4).
constexpr ConvAlgo kAlgos[3] = {ConvAlgo::direct, ConvAlgo::winograd2, ConvAlgo::winograd4};
void fwd_din_errors(const Table& k, Precision p, const Data& x, double err[3][2]) {
  const Conv3x3Dims& d = x.d;
  std::vector<double> y, sy, de, sd;
  exact_forward(y, sy, x.in.data(), x.batch, d.ih, d.iw, d.cin, 0, x.w.data(), d.cout, nullptr, 4);
  const std::vector<float> wt = flip_transpose(x.w, d.cin, d.cout);
  exact_forward(de, sd, x.dout.data(), x.batch, d.oh, d.ow, d.cout, 2, wt.data(), d.cin, nullptr, 4);
  for (int a = 0; a < 3; ++a) {
    ConvWorkspace ws(d, x.batch);
    std::vector<float> out(y.size()), din(x.in.size());
    conv3x3_forward(out.data(), x.in.data(), x.w.data(), nullptr, d, x.batch, false, k, p, kAlgos[a]);
    conv3x3_backward_input(din.data(), x.dout.data(), x.w.data(), d, x.batch, ws, k, p, kAlgos[a]);
    err[a][0] = rel_rms(out, y);
    err[a][1] = rel_rms(din, de);
  }
}

TEST(Winograd, ErrorAgainstDirect) {
  const Table& k = table();
  for (const Shape& s : {Shape{11, 11, 32, 32, 8}, Shape{9, 9, 32, 32, 8}, Shape{7, 7, 32, 32, 8},
                         Shape{41, 41, 32, 32, 2}, Shape{37, 37, 32, 32, 2}}) {
    SCOPED_TRACE(name(s));
    Data x(s);
    // Activations are ReLU outputs: non-negative, as in the encoder.
    for (float& v : x.in) v = std::fabs(v);
    const Conv3x3Dims& d = x.d;
    std::vector<double> dwe(x.w.size(), 0.0);
    for (int b = 0; b < x.batch; ++b) {
      for (int oy = 0; oy < d.oh; ++oy) {
        for (int ox = 0; ox < d.ow; ++ox) {
          const float* g = x.dout.data() + ((static_cast<size_t>(b) * d.oh + oy) * d.ow + ox) * s.cout;
          for (int kk = 0; kk < 9; ++kk) {
            const float* px = x.in.data() + ((static_cast<size_t>(b) * s.ih + oy + kk / 3) * s.iw + ox + kk % 3) * s.cin;
            for (int ci = 0; ci < s.cin; ++ci) {
              for (int co = 0; co < s.cout; ++co) {
                dwe[(static_cast<size_t>(kk) * s.cin + ci) * s.cout + co] += static_cast<double>(px[ci]) * g[co];
              }
            }
          }
        }
      }
    }
    double fd[3][2], err[3][3];
    fwd_din_errors(k, Precision::fp32, x, fd);
    for (int a = 0; a < 3; ++a) {
      ConvWorkspace ws(d, x.batch);
      std::vector<float> dw(x.w.size(), 0.0f);
      conv3x3_backward_weight(dw.data(), nullptr, x.in.data(), x.dout.data(), d, x.batch, ws, k,
                              Precision::fp32, kAlgos[a]);
      err[a][0] = fd[a][0];
      err[a][1] = fd[a][1];
      err[a][2] = rel_rms(dw, dwe);
    }
    std::printf("%s relative RMS error vs fp64 (fwd / din / dw): direct %.2e %.2e %.2e, F2 %.2e "
                "%.2e %.2e, F4 %.2e %.2e %.2e\n",
                name(s).c_str(), err[0][0], err[0][1], err[0][2], err[1][0], err[1][1], err[1][2],
                err[2][0], err[2][1], err[2][2]);
    for (int op = 0; op < 3; ++op) {
      EXPECT_LE(err[1][op], 2.0 * err[0][op] + 1e-7) << op;
      EXPECT_LE(err[2][op], kGoldenWino4Factor * err[0][op] + 1e-7) << op;
    }
  }
}

TEST(Winograd, BitIdenticalAcrossThreads) {
  const Shape s{39, 39, 32, 32, 40};
  const Data x(s);
  for (const Table* k : tables()) {
    if (k->isa == Isa::reference) continue;  // slow; its determinism is the same driver's
    for (int m : {2, 4}) {
      std::vector<float> r[2][3];
      for (int t = 0; t < 2; ++t) {
        test::Threads limit(t + 1);
        ConvWorkspace ws(x.d, x.batch);
        r[t][0].resize(x.dout.size());
        r[t][1].resize(x.in.size());
        r[t][2].assign(x.w.size() + x.b.size(), 0.0f);
        conv3x3_forward(r[t][0].data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true,
                        *k, Precision::fp32, algo_for(m));
        conv3x3_backward_input(r[t][1].data(), x.dout.data(), x.w.data(), x.d, x.batch, ws, *k,
                               Precision::fp32, algo_for(m));
        conv3x3_backward_weight(r[t][2].data(), r[t][2].data() + x.w.size(), x.in.data(),
                                x.dout.data(), x.d, x.batch, ws, *k, Precision::fp32,
                                algo_for(m));
      }
      for (int i = 0; i < 3; ++i) EXPECT_EQ(r[0][i], r[1][i]) << k->name << " F" << m << " " << i;
    }
  }
}

TEST(Winograd, AlgorithmNamesAndScope) {
  EXPECT_EQ(parse_conv_algo("direct"), ConvAlgo::direct);
  EXPECT_EQ(parse_conv_algo("winograd"), ConvAlgo::winograd4);
  EXPECT_EQ(parse_conv_algo("winograd2"), ConvAlgo::winograd2);
  EXPECT_EQ(parse_conv_algo("winograd4"), ConvAlgo::winograd4);
  EXPECT_THROW(parse_conv_algo("winograd3"), Error);
  EXPECT_THROW(parse_conv_algo(""), Error);
  const Conv3x3Dims s1 = make_conv3x3_dims(9, 9, 32, 32, 1), s2 = make_conv3x3_dims(9, 9, 9, 32, 2);
  EXPECT_TRUE(uses_winograd(ConvAlgo::winograd4, s1, Precision::fp32));
  EXPECT_FALSE(uses_winograd(ConvAlgo::winograd4, s2, Precision::fp32));
  EXPECT_TRUE(uses_winograd(ConvAlgo::winograd4, s1, Precision::bf16));
  EXPECT_TRUE(uses_winograd(ConvAlgo::winograd4, s1, Precision::bf16, ConvOp::backward_input));
  EXPECT_FALSE(uses_winograd(ConvAlgo::winograd4, s1, Precision::bf16, ConvOp::backward_weight));
  EXPECT_TRUE(uses_winograd(ConvAlgo::winograd4, s1, Precision::fp32, ConvOp::backward_weight));
  EXPECT_THROW(parse_conv_algo("fast", "HANDS_CONV_BF16"), Error);
  EXPECT_FALSE(uses_winograd(ConvAlgo::direct, s1, Precision::fp32));
}

// The encoder follows set_conv_algo: Winograd changes the bits of convs 2-4's outputs and
// gradients (it is really used) but stays within 1e-4 relative of direct.
TEST(Winograd, EncoderFollowsTheSwitch) {
  learn::ParamStore ps;
  learn::Encoder::Config cfg;
  cfg.height = cfg.width = 32;
  const learn::Encoder enc(ps, cfg);
  ps.finalize();
  enc.init(ps, 3, 0);
  const int batch = 3;
  learn::Encoder::Acts acts(enc, batch);
  const auto obs = test::random_u8(static_cast<size_t>(batch) * 32 * 32 * cfg.channels, 5);
  const auto dout = random_vec(static_cast<size_t>(batch) * enc.out_dim(), 6);
  const ConvAlgo before = conv_algo();
  std::vector<float> out[2], grad[2];
  for (int t = 0; t < 2; ++t) {
    set_conv_algo(t ? ConvAlgo::winograd4 : ConvAlgo::direct);
    ps.zero_grad();
    const float* y = enc.forward(ps, acts, obs.data(), batch);
    out[t].assign(y, y + static_cast<size_t>(batch) * enc.out_dim());
    enc.backward(ps, acts, dout.data());
    grad[t].assign(ps.grads(), ps.grads() + ps.size());
  }
  set_conv_algo(before);
  EXPECT_NE(out[0], out[1]);
  EXPECT_NE(grad[0], grad[1]);
  EXPECT_LE(test::max_err(out[1], out[0], 1e-5, 1e-4), 1.0);
  EXPECT_LE(test::max_err(grad[1], grad[0], 1e-4, 1e-3), 1.0);
}

// ---- bf16 Winograd (forward and input gradient) ------------------------------------------------
//
// The bound. The transformed weights U = G w G^T (fp64, rounded to fp32, then to bf16) and the
// transformed input tile V = B^T d B (fp32, then rounded to bf16) each carry one bf16 rounding,
// |e| <= 2^-8, on top of the fp32 errors above, so every term of the transformed-domain product
// is off by at most (1 + 2^-8)^2 - 1 = 2^-7 + 2^-16 of its absolute value, and
//   |y^ - y| <= (2^-7 + 2^-16 + 2 gamma_n) S
// with the same S (the Winograd expression in absolute values) and n as the fp32 forward; a bf16
// output adds its own rounding, 2^-8 |y^|. S is at most kappa^2 sum |w| |x| (kappa^2 = 16 for
// F(2x2), 860 for F(4x4)), so the worst case is loose for F(4x4); the typical error is checked
// as well, against the bf16 direct kernels' on the same data (ErrorAgainstDirectBf16).

constexpr double kBf16Term = 1.0 / 128 + 1.0 / 65536;  // 2^-7 + 2^-16

// The tables with bf16 Winograd entries this CPU runs (the reference twin always).
std::vector<const Table*> bf16_wino_tables() {
  std::vector<const Table*> out = {&table_for(Isa::reference)};
  for (Isa isa : {Isa::avx512bf16, Isa::amx}) {
    if (isa_supported(isa) && table_for(isa).wino4_fwd_bf16) out.push_back(&table_for(isa));
  }
  return out;
}

std::vector<uint16_t> to_bf16_bits(const std::vector<float>& x) {
  std::vector<uint16_t> out(x.size());
  for (size_t i = 0; i < x.size(); ++i) out[i] = bf16s::bits(x[i]);
  return out;
}

std::vector<float> from_bf16_bits(const std::vector<uint16_t>& x) {
  std::vector<float> out(x.size());
  for (size_t i = 0; i < x.size(); ++i) out[i] = bf16s::value(x[i]);
  return out;
}

TEST(WinogradBf16, ForwardWithinBound) {
  for (const Table* k : bf16_wino_tables()) {
    for (int m : {2, 4}) {
      double worst = 0.0;
      for (const Shape& s : shapes()) {
        SCOPED_TRACE(std::string(k->name) + " F" + std::to_string(m) + " " + name(s));
        const Data x(s);
        // fp32 input (the per-call path) and bf16 input (the pipeline), the latter compared with
        // the exact convolution of the bf16 values.
        const std::vector<uint16_t> in16 = to_bf16_bits(x.in);
        const std::vector<float> in16f = from_bf16_bits(in16);
        for (int src = 0; src < 2; ++src) {
          std::vector<double> y, sabs;
          exact_forward(y, sabs, src ? in16f.data() : x.in.data(), x.batch, s.ih, s.iw, s.cin, 0,
                        x.w.data(), s.cout, x.b.data(), m);
          const double g = kBf16Term + 2 * gamma(s.cin + 4 * alpha(m) + 3);
          std::vector<double> bound(sabs.size()), yr(y.size()), bound16(sabs.size());
          for (size_t i = 0; i < y.size(); ++i) {
            bound[i] = g * sabs[i];
            yr[i] = y[i] > 0.0 ? y[i] : 0.0;
            bound16[i] = bound[i] + (std::fabs(y[i]) + bound[i]) / 256;
          }
          std::vector<float> out(y.size(), -7.0f), out_lin(y.size(), -7.0f);
          std::vector<uint16_t> o16(y.size() + 64, 0x7FC0);
          if (src == 0) {
            conv3x3_forward(out.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true, *k,
                            Precision::bf16, algo_for(m));
            conv3x3_forward(out_lin.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch,
                            false, *k, Precision::bf16, algo_for(m));
          } else {
            conv3x3_forward_bf16_to_bf16(o16.data(), in16.data(), x.w.data(), x.b.data(), x.d,
                                         x.batch, true, *k, algo_for(m));
            conv3x3_forward_from_bf16(out_lin.data(), in16.data(), x.w.data(), x.b.data(), x.d,
                                      x.batch, false, *k, algo_for(m));
            o16.resize(y.size());
            out = from_bf16_bits(o16);
          }
          const double r = worst_ratio(out, yr, src ? bound16 : bound);
          const double rl = worst_ratio(out_lin, y, bound);
          EXPECT_LE(r, 1.0) << "src " << src;
          EXPECT_LE(rl, 1.0) << "src " << src;
          worst = std::max({worst, r, rl});
        }
      }
      std::printf("%s bf16 F(%dx%d) forward: worst |err| / bound = %.3g\n", k->name, m, m, worst);
    }
  }
}

TEST(WinogradBf16, InputGradientWithinBound) {
  for (const Table* k : bf16_wino_tables()) {
    for (int m : {2, 4}) input_gradient_worst(*k, m, Precision::bf16, kBf16Term);
  }
}

// The typical error, which the worst-case bound cannot pin down for F(4x4): relative RMS error
// against fp64 on the DrQ-v2 shapes (ReLU-like non-negative inputs), next to the bf16 direct
// kernels' on the same data. Limits: the measured worst ratios (AVX512-BF16, 2026-12-23: F(2x2)
// 1.36 forward / 1.73 input gradient, F(4x4) 5.9 / 10.9; README, "bf16 Winograd") with margin.
// F(4x4)'s transformed tile (B^T d B, entries up to 100 |d|) carries its bf16 rounding into
// outputs that are sums of much smaller terms, hence its larger error.
constexpr double kBf16Wino2Factor = 2.0;
constexpr double kBf16Wino4Factor = 13.0;

TEST(WinogradBf16, ErrorAgainstDirectBf16) {
  const Table& k = table();
  if (!bf16_supported(k) || !k.wino4_fwd_bf16) GTEST_SKIP() << "no bf16 kernels on this CPU";
  for (const Shape& s : {Shape{41, 41, 32, 32, 2}, Shape{39, 39, 32, 32, 2},
                         Shape{37, 37, 32, 32, 2}, Shape{11, 11, 32, 32, 8}}) {
    SCOPED_TRACE(name(s));
    Data x(s);
    for (float& v : x.in) v = std::fabs(v);
    double err[3][2];
    fwd_din_errors(k, Precision::bf16, x, err);
    std::printf("%s bf16 relative RMS error vs fp64 (fwd / din): direct %.2e %.2e, F2 %.2e %.2e "
                "(x%.2f x%.2f), F4 %.2e %.2e (x%.2f x%.2f)\n",
                name(s).c_str(), err[0][0], err[0][1], err[1][0], err[1][1],
                err[1][0] / err[0][0], err[1][1] / err[0][1], err[2][0], err[2][1],
                err[2][0] / err[0][0], err[2][1] / err[0][1]);
    for (int op = 0; op < 2; ++op) {
      EXPECT_LE(err[1][op], kBf16Wino2Factor * err[0][op]) << op;
      EXPECT_LE(err[2][op], kBf16Wino4Factor * err[0][op]) << op;
    }
  }
}

// The SIMD kernels against the scalar twin: the same roundings, so they differ only where fp32
// summation order flips a bf16 rounding of a transformed value (rare, one bf16 ulp): relative
// RMS difference far below the bf16 error itself.
TEST(WinogradBf16, SimdMatchesTwin) {
  const Table& ref = table_for(Isa::reference);
  for (const Table* k : bf16_wino_tables()) {
    if (k->isa == Isa::reference) continue;
    for (int m : {2, 4}) {
      for (const Shape& s : shapes()) {
        SCOPED_TRACE(std::string(k->name) + " F" + std::to_string(m) + " " + name(s));
        const Data x(s);
        std::vector<float> a(static_cast<size_t>(x.batch) * x.d.oh * x.d.ow * s.cout), b(a.size());
        conv3x3_forward(a.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, false, *k,
                        Precision::bf16, algo_for(m));
        conv3x3_forward(b.data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, false, ref,
                        Precision::bf16, algo_for(m));
        double se = 0.0, sv = 0.0;
        for (size_t i = 0; i < a.size(); ++i) {
          se += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
          sv += double(b[i]) * b[i];
        }
        EXPECT_LE(std::sqrt(se / sv), 2e-4);
      }
    }
  }
}

TEST(WinogradBf16, BitIdenticalAcrossThreads) {
  const Shape s{39, 39, 32, 32, 20};
  const Data x(s);
  for (const Table* k : bf16_wino_tables()) {
    if (k->isa == Isa::reference) continue;
    for (int m : {2, 4}) {
      std::vector<float> r[2][2];
      for (int t = 0; t < 2; ++t) {
        test::Threads limit(t + 1);
        ConvWorkspace ws(x.d, x.batch);
        r[t][0].resize(x.dout.size());
        r[t][1].resize(x.in.size());
        conv3x3_forward(r[t][0].data(), x.in.data(), x.w.data(), x.b.data(), x.d, x.batch, true,
                        *k, Precision::bf16, algo_for(m));
        conv3x3_backward_input(r[t][1].data(), x.dout.data(), x.w.data(), x.d, x.batch, ws, *k,
                               Precision::bf16, algo_for(m));
      }
      for (int i = 0; i < 2; ++i) EXPECT_EQ(r[0][i], r[1][i]) << k->name << " F" << m << " " << i;
    }
  }
}

// Without bf16 Winograd kernels, asking for them is one clear error.
TEST(WinogradBf16, TableWithoutKernelsIsAnError) {
  Table t = table_for(Isa::reference);
  t.wino4_fwd_bf16 = nullptr;
  const Shape s{9, 9, 4, 4, 1};
  const Data x(s);
  std::vector<float> out(x.dout.size());
  EXPECT_THROW(conv3x3_forward(out.data(), x.in.data(), x.w.data(), nullptr, x.d, 1, false, t,
                               Precision::bf16, ConvAlgo::winograd4),
               Error);
}

}  // namespace
}  // namespace hands::kernels

// The FLOP counts bench_update reports (executed vs direct): hand-counted for the DrQ-v2
// conv4 shape (37 -> 35, 32 -> 32). F(4x4): 9 x 9 tiles; per tile the 36 GEMMs 2 * 36 * 32 * 32,
// the input transform 2 passes x 6 columns x 22 nonzeros of B^T x 2 per channel, the output
// transform (6 + 4) columns x 18 nonzeros of A^T x 2 per channel.
TEST(Winograd, FlopCounts) {
  namespace kn = hands::kernels;
  const kn::Conv3x3Dims d = kn::make_conv3x3_dims(37, 37, 32, 32, 1);
  const double direct = 2.0 * 9 * 32 * 32 * 35 * 35 * 3;
  for (kn::ConvOp op : {kn::ConvOp::forward, kn::ConvOp::backward_weight, kn::ConvOp::backward_input}) {
    EXPECT_EQ(kn::conv3x3_flops(d, 3, op, kn::ConvAlgo::direct, kn::Precision::fp32), direct);
    // bf16 Winograd counts as fp32 Winograd (same transforms and GEMM sizes), except the bf16
    // weight gradient, which runs direct whatever the algorithm.
    EXPECT_EQ(kn::conv3x3_flops(d, 3, op, kn::ConvAlgo::winograd4, kn::Precision::bf16),
              op == kn::ConvOp::backward_weight
                  ? direct
                  : kn::conv3x3_flops(d, 3, op, kn::ConvAlgo::winograd4, kn::Precision::fp32));
  }
  const double per_tile4 = 2.0 * 36 * 32 * 32 + (2.0 * 2 * 6 * 22) * 32 + (2.0 * 10 * 18) * 32;
  EXPECT_EQ(kn::conv3x3_flops(d, 3, kn::ConvOp::forward, kn::ConvAlgo::winograd4, kn::Precision::fp32),
            81 * per_tile4 * 3);
  EXPECT_EQ(kn::conv3x3_flops(d, 3, kn::ConvOp::backward_weight, kn::ConvAlgo::winograd4,
                              kn::Precision::fp32),
            81 * per_tile4 * 3);
  // The input gradient's output is the 37 x 37 input: 10 x 10 (ragged) tiles.
  EXPECT_EQ(kn::conv3x3_flops(d, 3, kn::ConvOp::backward_input, kn::ConvAlgo::winograd4,
                              kn::Precision::fp32),
            100 * per_tile4 * 3);
  // F(2x2): 18 x 18 tiles, 16 GEMMs, B^T 8 nonzeros, A^T 6.
  const double per_tile2 = 2.0 * 16 * 32 * 32 + (2.0 * 2 * 4 * 8) * 32 + (2.0 * 6 * 6) * 32;
  EXPECT_EQ(kn::conv3x3_flops(d, 3, kn::ConvOp::forward, kn::ConvAlgo::winograd2, kn::Precision::fp32),
            324 * per_tile2 * 3);
  EXPECT_LT(81 * per_tile4 * 3, 0.4 * direct);
  const kn::Conv3x3Dims s2 = kn::make_conv3x3_dims(84, 84, 9, 32, 2);
  EXPECT_EQ(kn::conv3x3_flops(s2, 2, kn::ConvOp::forward, kn::ConvAlgo::winograd4, kn::Precision::fp32),
            2.0 * 9 * 9 * 32 * 41 * 41 * 2);
}

// Issue 13: Winograd F(4x4) is the process default for the fp32 stride-1 layers (HANDS_CONV
// unset); direct stays one HANDS_CONV=direct away.
TEST(Winograd, DefaultIsF4) {
  if (const char* env = std::getenv("HANDS_CONV"); env && *env) {
    GTEST_SKIP() << "HANDS_CONV=" << env << " picks the algorithm";
  }
  EXPECT_EQ(hands::kernels::conv_algo(), hands::kernels::ConvAlgo::winograd4);
}
