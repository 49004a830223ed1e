// Linear, Adam, orthogonal init, augmentation, sampling and dispatch.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/threads.hpp"
#include "learn/kernels/kernels.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::kernels {
namespace {

using test::max_err;
using test::random_u8;
using test::random_vec;

struct LinShape {
  int batch, k, n;
};

TEST(Linear, SimdMatchesReference) {
  const Table& ref = table_for(Isa::reference);
  const LinShape shapes[] = {{1, 1, 1},   {1, 7, 3},    {2, 16, 4},   {3, 17, 5},   {5, 33, 9},
                             {4, 64, 4},  {7, 65, 50},  {9, 100, 13}, {33, 129, 2}, {40, 600, 7},
                             {2, 2050, 50}, {3, 1031, 1}};
  for (Isa isa : test::simd_isas()) {
    const Table& k = table_for(isa);
    for (const LinShape& s : shapes) {
      SCOPED_TRACE(std::string(isa_name(isa)) + " " + std::to_string(s.batch) + "x" +
                   std::to_string(s.k) + "->" + std::to_string(s.n));
      const auto x = random_vec(static_cast<size_t>(s.batch) * s.k, 1);
      const auto w = random_vec(static_cast<size_t>(s.n) * s.k, 2);
      const auto b = random_vec(static_cast<size_t>(s.n), 3);
      const auto dy = random_vec(static_cast<size_t>(s.batch) * s.n, 4);
      auto run = [&](const Table& t) {
        std::vector<float> y(dy.size()), dx(x.size()), dw(w.size(), 1.0f), db(b.size(), 1.0f);
        linear_forward(y.data(), x.data(), w.data(), b.data(), s.batch, s.k, s.n, t);
        linear_backward(dx.data(), dw.data(), db.data(), dy.data(), x.data(), w.data(), s.batch,
                        s.k, s.n, t);
        return std::vector<std::vector<float>>{y, dx, dw, db};
      };
      const auto a = run(k), e = run(ref);
      const double tol = 1e-6 * std::sqrt(static_cast<double>(s.k + s.batch + s.n));
      for (size_t i = 0; i < a.size(); ++i) EXPECT_LE(max_err(a[i], e[i], 10 * tol, tol), 1.0) << i;
    }
  }
}

TEST(Linear, ReferenceMatchesDefinition) {
  const int batch = 3, k = 5, n = 4;
  const auto x = random_vec(batch * k, 1), w = random_vec(n * k, 2), b = random_vec(n, 3);
  std::vector<float> y(batch * n);
  linear_forward(y.data(), x.data(), w.data(), b.data(), batch, k, n, table_for(Isa::reference));
  for (int r = 0; r < batch; ++r) {
    for (int j = 0; j < n; ++j) {
      double s = b[j];
      for (int i = 0; i < k; ++i) s += static_cast<double>(x[r * k + i]) * w[j * k + i];
      EXPECT_NEAR(y[r * n + j], s, 1e-5);
    }
  }
}

// Three Adam steps computed by hand (in double) from PyTorch's formulas.
TEST(Adam, MatchesHandComputedSteps) {
  const AdamConfig cfg{1e-3, 0.9, 0.999, 1e-8};
  for (Isa isa : {Isa::reference, Isa::avx2, Isa::avx512}) {
    if (!isa_supported(isa)) continue;
    SCOPED_TRACE(isa_name(isa));
    const size_t n = 37;  // ragged for every vector width
    std::vector<float> p(n), m(n, 0.0f), v(n, 0.0f), g(n);
    std::vector<double> pe(n), me(n, 0.0), ve(n, 0.0);
    for (size_t i = 0; i < n; ++i) pe[i] = p[i] = 0.1f * static_cast<float>(i) - 1.0f;
    for (int t = 1; t <= 3; ++t) {
      for (size_t i = 0; i < n; ++i) g[i] = std::sin(static_cast<float>(i * t)) * 0.5f;
      adam_step(p.data(), m.data(), v.data(), g.data(), n, cfg, t, table_for(isa));
      for (size_t i = 0; i < n; ++i) {
        me[i] = 0.9 * me[i] + 0.1 * g[i];
        ve[i] = 0.999 * ve[i] + 0.001 * static_cast<double>(g[i]) * g[i];
        const double mhat = me[i] / (1.0 - std::pow(0.9, t));
        const double vhat = ve[i] / (1.0 - std::pow(0.999, t));
        pe[i] -= 1e-3 * mhat / (std::sqrt(vhat) + 1e-8);
      }
    }
    for (size_t i = 0; i < n; ++i) {
      EXPECT_NEAR(p[i], pe[i], 1e-6) << i;
      EXPECT_NEAR(m[i], me[i], 1e-7) << i;
      EXPECT_NEAR(v[i], ve[i], 1e-9) << i;
    }
  }
  // The first step moves every parameter with a non-zero gradient by lr (sign of g).
  float p = 1.0f, m = 0.0f, v = 0.0f, g = 0.5f;
  adam_step(&p, &m, &v, &g, 1, cfg, 1);
  EXPECT_NEAR(p, 1.0f - 1e-3f, 1e-7f);
}

TEST(OrthogonalInit, RowsOrColumnsAreOrthonormalTimesGain) {
  const int shapes[][2] = {{50, 200}, {32, 81}, {200, 50}, {16, 16}, {1, 7}};
  for (const auto& s : shapes) {
    const int rows = s[0], cols = s[1];
    const float gain = 1.4142135f;
    std::vector<float> w(static_cast<size_t>(rows) * cols);
    orthogonal_init(w.data(), rows, cols, gain, 7, 3);
    const bool wide = rows <= cols;
    const int nv = wide ? rows : cols, len = wide ? cols : rows;
    auto at = [&](int vec, int i) {
      return wide ? w[static_cast<size_t>(vec) * cols + i] : w[static_cast<size_t>(i) * cols + vec];
    };
    for (int a = 0; a < nv; ++a) {
      for (int b = 0; b < nv; ++b) {
        double dot = 0.0;
        for (int i = 0; i < len; ++i) dot += static_cast<double>(at(a, i)) * at(b, i);
        EXPECT_NEAR(dot, a == b ? gain * gain : 0.0, 1e-5) << rows << "x" << cols;
      }
    }
  }
  // Deterministic in (seed, stream).
  std::vector<float> a(60), b(60), c(60);
  orthogonal_init(a.data(), 6, 10, 1.0f, 1, 2);
  orthogonal_init(b.data(), 6, 10, 1.0f, 1, 2);
  orthogonal_init(c.data(), 6, 10, 1.0f, 1, 3);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(RandomShift, MatchesPadAndCrop) {
  const int batch = 3, f = 3, h = 10, w = 13, pad = 4;
  std::vector<std::vector<uint8_t>> frames;
  for (int i = 0; i < batch * f; ++i) frames.push_back(random_u8(3 * h * w, 10 + i));
  std::vector<const uint8_t*> ptrs;
  for (auto& fr : frames) ptrs.push_back(fr.data());
  const int shifts[] = {0, 8, 4, 4, 7, 1};
  std::vector<uint8_t> out(static_cast<size_t>(batch) * h * w * 3 * f);
  random_shift_u8(out.data(), ptrs.data(), shifts, batch, f, h, w, pad);
  for (int b = 0; b < batch; ++b) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        for (int fi = 0; fi < f; ++fi) {
          for (int c = 0; c < 3; ++c) {
            // Pad then crop: padded coordinate (y + dy, x + dx) is source (y + dy - pad) clamped.
            const int sy = std::clamp(y + shifts[2 * b + 1] - pad, 0, h - 1);
            const int sx = std::clamp(x + shifts[2 * b] - pad, 0, w - 1);
            const uint8_t e = frames[b * f + fi][(c * h + sy) * w + sx];
            ASSERT_EQ(out[((static_cast<size_t>(b) * h + y) * w + x) * 3 * f + 3 * fi + c], e);
          }
        }
      }
    }
  }
  const int bad[] = {9, 0};
  EXPECT_THROW(random_shift_u8(out.data(), ptrs.data(), bad, 1, f, h, w, pad), Error);
}

TEST(RandomShift, DrawnShiftsAreInRangeAndCounterBased) {
  std::vector<int> a(2 * 1000), b(2 * 10);
  draw_shifts(a.data(), 1000, 4, 5, 1, 100);
  draw_shifts(b.data(), 10, 4, 5, 1, 105);
  int seen[9] = {};
  for (int s : a) {
    ASSERT_GE(s, 0);
    ASSERT_LE(s, 8);
    ++seen[s];
  }
  for (int c : seen) EXPECT_GT(c, 150);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(b[i], a[10 + i]);  // sample 105 = sample 5 of a
}

TEST(Sampling, NormalIsCounterBasedAndStandard) {
  std::vector<float> a(100001), b(10);
  normal_fill(a.data(), a.size(), 3, 4, 1000);
  normal_fill(b.data(), b.size(), 3, 4, 1000 + 7);  // block 7 = elements 14, 15, ...
  for (int i = 0; i < 10; ++i) EXPECT_EQ(b[i], a[14 + i]);
  double s = 0, ss = 0;
  for (float x : a) {
    s += x;
    ss += static_cast<double>(x) * x;
  }
  const double na = static_cast<double>(a.size());
  const double mean = s / na, var = ss / na - mean * mean;
  EXPECT_NEAR(mean, 0.0, 0.02);
  EXPECT_NEAR(var, 1.0, 0.02);
  // Thread count never matters: the fill is a pure function of (seed, stream, counter).
  std::vector<float> c(a.size());
  {
    test::Threads one(1);
    normal_fill(c.data(), c.size(), 3, 4, 1000);
  }
  EXPECT_EQ(a, c);
}

TEST(Sampling, PolicySampleClipsNoiseAndAction) {
  const size_t n = 20000;
  std::vector<float> mu(n), a(n), eps(n);
  for (size_t i = 0; i < n; ++i) mu[i] = (i % 2) ? 0.95f : -0.2f;
  policy_sample(a.data(), mu.data(), 1.0f, 0.3f, n, 1, 2, 3);
  normal_fill(eps.data(), n, 1, 2, 3);
  for (size_t i = 0; i < n; ++i) {
    const float e = std::clamp(eps[i], -0.3f, 0.3f);
    EXPECT_EQ(a[i], std::clamp(mu[i] + e, -1.0f + 1e-6f, 1.0f - 1e-6f));
    ASSERT_LT(std::fabs(a[i]), 1.0f);
  }
  policy_sample(a.data(), mu.data(), 0.5f, 0.0f, n, 1, 2, 3);  // unclipped noise
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(a[i], std::clamp(mu[i] + 0.5f * eps[i], -1.0f + 1e-6f, 1.0f - 1e-6f));
  }
}

TEST(Elementwise, LayerNormMinMseConcat) {
  const int batch = 3, n = 50;
  const auto x = random_vec(batch * n, 1, 3.0f), gamma = random_vec(n, 2), beta = random_vec(n, 3);
  std::vector<float> y(batch * n), mean(batch), rstd(batch);
  layernorm_forward(y.data(), mean.data(), rstd.data(), x.data(), gamma.data(), beta.data(), batch,
                    n);
  for (int b = 0; b < batch; ++b) {
    double mu = 0, var = 0;
    for (int i = 0; i < n; ++i) mu += x[b * n + i];
    mu /= n;
    for (int i = 0; i < n; ++i) var += (x[b * n + i] - mu) * (x[b * n + i] - mu);
    var /= n;
    for (int i = 0; i < n; ++i) {
      const double e = (x[b * n + i] - mu) / std::sqrt(var + 1e-5) * gamma[i] + beta[i];
      EXPECT_NEAR(y[b * n + i], e, 1e-5);
    }
  }
  const float a[] = {1, -2, 3}, bb[] = {2, -3, 3}, g[] = {1, 1, 1};
  float o[3], da[3] = {}, db[3] = {};
  min_forward(o, a, bb, 3);
  EXPECT_EQ(o[0], 1);
  EXPECT_EQ(o[1], -3);
  min_backward(da, db, g, a, bb, 3);
  EXPECT_EQ(da[0] + db[0] + da[1] + db[1] + da[2] + db[2], 3.0f);
  EXPECT_EQ(db[1], 1.0f);
  const float t[] = {0, 0, 1};
  float dp[3] = {};
  EXPECT_NEAR(mse_loss(dp, a, t, 3), (1.0 + 4.0 + 4.0) / 3.0, 1e-6);
  EXPECT_NEAR(dp[1], 2.0 * -2.0 / 3.0, 1e-6);
  const float p0[] = {1, 2, 3, 4}, p1[] = {5, 6};
  const ConcatPart parts[] = {{p0, 2}, {p1, 1}};
  float cat[6];
  concat_rows(cat, parts, 2, 2);
  const float want[] = {1, 2, 5, 3, 4, 6};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(cat[i], want[i]);
  float g0[4], g1[2];
  const ConcatGrad grads[] = {{g0, 2}, {g1, 1}};
  concat_rows_backward(grads, 2, want, 2);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(g0[i], p0[i]);
  EXPECT_EQ(g1[1], 6.0f);
}

// The l2 ablation's loss as the authors' code: rows normalised to unit length before the MSE,
// the gradient through the normalisation into pred only. Hand-built rows whose answers are
// known in closed form; the plain MSE of the raw rows (the previous formula) gets every one wrong.
TEST(NormalizedMse, HandBuiltRows) {
  // Row 0: pred = 2 * target (same direction): loss 0 and no gradient, whatever the length
  // (the raw MSE: mean((2t - t)^2) = |t|^2 / 3 = 25 / 3, gradient 2 t / 6 != 0).
  // Row 1: pred = (0, 2, 0) orthogonal to target (1, 0, 0): u - v = (-1, 1, 0), squared sum 2.
  const float pred[] = {6, 8, 0, 0, 2, 0};
  const float target[] = {3, 4, 0, 1, 0, 0};
  float d[6] = {};
  const double loss = normalized_mse_loss(d, pred, target, 2, 3, 1.5f);
  EXPECT_NEAR(loss, 2.0 / 6.0, 1e-7);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(d[j], 0.0, 1e-7) << j;
  // Row 1: dL/du = 2 (u - v) / 6 * 1.5 = (-0.5, 0.5, 0); projected off u = (0, 1, 0) and divided
  // by |p| = 2: (-0.25, 0, 0). Moving pred along itself changes nothing (d . pred = 0).
  EXPECT_NEAR(d[3], -0.25, 1e-7);
  EXPECT_NEAR(d[4], 0.0, 1e-7);
  EXPECT_NEAR(d[5], 0.0, 1e-7);
  EXPECT_NE(mse_loss(nullptr, pred, target, 6), loss);  // the raw formula differs
  // Scaling either input by any positive factor leaves the loss unchanged and scales pred's
  // gradient by its inverse.
  const float pred10[] = {60, 80, 0, 0, 20, 0}, target_small[] = {0.03f, 0.04f, 0, 1e-3f, 0, 0};
  float d10[6] = {};
  EXPECT_NEAR(normalized_mse_loss(d10, pred10, target_small, 2, 3, 1.5f), loss, 1e-7);
  for (int j = 0; j < 6; ++j) EXPECT_NEAR(d10[j], d[j] / 10, 1e-8) << j;
  // Accumulates (+=) and skips the gradient when dpred is null.
  normalized_mse_loss(d, pred, target, 2, 3, 1.5f);
  EXPECT_NEAR(d[3], -0.5, 1e-7);
  EXPECT_NEAR(normalized_mse_loss(nullptr, pred, target, 2, 3), loss, 1e-7);
  // A zero row: the norm is clamped to eps (F.normalize), so u = 0, u - v = -v, loss |v|^2 = 1
  // over 3 values, and the gradient is g / eps (no projection: the clamp has no gradient).
  const float zero[] = {0, 0, 0}, t1[] = {0, 0, 1};
  float dz[3] = {};
  EXPECT_NEAR(normalized_mse_loss(dz, zero, t1, 1, 3), 1.0 / 3.0, 1e-7);
  EXPECT_NEAR(dz[2] * kNormalizeEps, -2.0 / 3.0, 1e-6);
  EXPECT_EQ(dz[0], 0.0f);
}

// Against a double-precision reference written from the definition, at the training sizes
// (B = 256, F = 50, z = tanh(N(0, 1)) as a trunk's output), and the gap to the raw formula
// the agent used before, weighted as each is weighted in the objective: alpha / B for the
// authors', alpha for the raw one (alpha = 1e8).
TEST(NormalizedMse, MatchesDoubleReferenceAtTrainingSize) {
  const int B = 256, F = 50;
  const size_t n = static_cast<size_t>(B) * F;
  std::vector<float> p(n), t(n);
  normal_fill(p.data(), n, 5, 1, 0);
  normal_fill(t.data(), n, 5, 2, 0);
  for (size_t i = 0; i < n; ++i) {
    p[i] = std::tanh(p[i]);
    t[i] = std::tanh(t[i]);
  }
  const float alpha = 1e8f, w = alpha / B;
  std::vector<float> d(n, 0.0f);
  const double loss = normalized_mse_loss(d.data(), p.data(), t.data(), B, F, w);
  double want = 0, grad_err = 0, grad_max = 0, grad_ss = 0;
  for (int r = 0; r < B; ++r) {
    const float* pr = &p[static_cast<size_t>(r) * F];
    const float* tr = &t[static_cast<size_t>(r) * F];
    double pn = 0, tn = 0;
    for (int j = 0; j < F; ++j) {
      pn += double(pr[j]) * pr[j];
      tn += double(tr[j]) * tr[j];
    }
    pn = std::sqrt(pn);
    tn = std::sqrt(tn);
    // g_j = 2 w (u_j - v_j) / n; dp_k = sum_j g_j (delta_jk - u_j u_k) / |p|.
    std::vector<double> g(F);
    double ug = 0;
    for (int j = 0; j < F; ++j) {
      const double e = pr[j] / pn - tr[j] / tn;
      want += e * e;
      g[j] = 2.0 * w * e / double(n);
      ug += pr[j] / pn * g[j];
    }
    for (int k = 0; k < F; ++k) {
      const double ref = (g[k] - pr[k] / pn * ug) / pn;
      grad_err = std::max(grad_err, std::fabs(ref - d[static_cast<size_t>(r) * F + k]));
      grad_max = std::max(grad_max, std::fabs(ref));
      grad_ss += ref * ref;
    }
  }
  want /= double(n);
  EXPECT_NEAR(loss, want, 1e-6 * want);
  EXPECT_LE(grad_err, 1e-5 * grad_max);
  std::vector<float> d_raw(n, 0.0f);
  const double raw = mse_loss(d_raw.data(), p.data(), t.data(), n, alpha);
  double raw_ss = 0;
  for (float v : d_raw) raw_ss += double(v) * v;
  const double rms_new = std::sqrt(grad_ss / double(n)), rms_raw = std::sqrt(raw_ss / double(n));
  std::printf("B=%d F=%d alpha=%.0e: weighted loss %.3g (authors', alpha/B) vs %.3g (raw, alpha); "
              "rms gradient per element %.3g vs %.3g (%.0fx)\n",
              B, F, double(alpha), w * loss, alpha * raw, rms_new, rms_raw, rms_raw / rms_new);
  // The raw formula pulls thousands of times harder (a factor B and about |z|^2).
  EXPECT_GT(rms_raw / rms_new, 1000.0);
}

TEST(Dispatch, TablesAndForcedChoice) {
  EXPECT_EQ(parse_isa("avx512"), Isa::avx512);
  EXPECT_EQ(parse_isa("reference"), Isa::reference);
  EXPECT_THROW(parse_isa("sse9"), Error);
  EXPECT_TRUE(isa_supported(Isa::reference));
  EXPECT_EQ(table_for(Isa::reference).isa, Isa::reference);
  for (Isa isa : {Isa::avx2, Isa::avx512}) {
    if (isa_supported(isa)) {
      EXPECT_EQ(table_for(isa).isa, isa);
    } else {
      EXPECT_THROW(table_for(isa), Error);
    }
  }
  // The process table honours HANDS_KERNELS (ctest runs the suite once per ISA that way).
  const char* env = std::getenv("HANDS_KERNELS");
  EXPECT_EQ(table().isa, env && *env ? parse_isa(env) : best_isa());
}

}  // namespace
}  // namespace hands::kernels
