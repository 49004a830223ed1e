// Finite-difference gradient checks for every layer and for encoder + trunk + MLP together.
// Losses are L = sum(R * output) for a fixed random R, accumulated in double. Coordinates where
// a perturbation flips any ReLU (a kink) are skipped.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "learn/kernels/kernels.hpp"
#include "learn/nn/layers.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::learn {
namespace {

namespace kn = hands::kernels;
using test::random_u8;
using test::random_vec;

struct Eval {
  double loss;
  uint64_t pattern;  // hash of every ReLU's on/off state
};

double dot(const float* a, const std::vector<float>& r) {
  double s = 0.0;
  for (size_t i = 0; i < r.size(); ++i) s += static_cast<double>(a[i]) * r[i];
  return s;
}

uint64_t relu_hash(uint64_t h, const float* a, size_t n) {
  for (size_t i = 0; i < n; ++i) h = (h ^ (a[i] > 0.0f ? 0x9E3779B97F4A7C15ull : 0x1ull)) * 0x100000001B3ull + i;
  return h;
}

// Checks grad (n) against central differences of f over up to `samples` coordinates of x (n).
void check(const std::string& what, float* x, const float* grad, size_t n,
           const std::function<Eval()>& f, double h, int samples = 24, double rtol = 2e-2) {
  SCOPED_TRACE(what);
  double scale = 0.0;
  for (size_t i = 0; i < n; ++i) scale = std::max(scale, std::fabs(static_cast<double>(grad[i])));
  const Eval e0 = f();
  const uint64_t base = e0.pattern;
  int checked = 0, skipped = 0;
  // Walk coordinates in a fixed stride, trying others when one sits at a kink.
  const size_t step = std::max<size_t>(1, n / samples);
  for (size_t j = 0; j < n && checked < samples; ++j) {
    const size_t i = (1 + j * step + j / samples) % n;
    // Shrink the step when it crosses a kink; skip the coordinate if it still does.
    const float saved = x[i];
    double hh = h;
    Eval p{}, m{};
    bool ok = false;
    for (int tries = 0; tries < 3 && !ok; ++tries, hh *= 0.1) {
      x[i] = saved + static_cast<float>(hh);
      p = f();
      x[i] = saved - static_cast<float>(hh);
      m = f();
      x[i] = saved;
      ok = p.pattern == base && m.pattern == base;
    }
    hh *= 10.0;
    if (!ok) {
      ++skipped;
      continue;
    }
    const double num = (p.loss - m.loss) / (2.0 * hh);
    const double ana = grad[i];
    // fp32 rounding of the forward pass (~1e-6 relative after a few layers) over the step.
    const double noise = 1e-6 * std::max(1.0, std::fabs(e0.loss)) / hh;
    EXPECT_NEAR(num, ana,
                noise + 1e-3 * scale + rtol * std::max(std::fabs(num), std::fabs(ana)))
        << "coordinate " << i << " step " << hh;
    ++checked;
  }
  EXPECT_GE(checked, std::min<int>(samples, static_cast<int>(n)) / 2)
      << "too many kinks (" << skipped << " skipped)";
}

TEST(GradCheck, Conv3x3) {
  for (int stride : {1, 2}) {
    const int batch = 2, ih = 9, iw = 11, cin = 5, cout = 7;
    const kn::Conv3x3Dims d = kn::make_conv3x3_dims(ih, iw, cin, cout, stride);
    auto x = random_vec(static_cast<size_t>(batch) * ih * iw * cin, 1);
    auto w = random_vec(static_cast<size_t>(9) * cin * cout, 2, 0.3f);
    auto b = random_vec(static_cast<size_t>(cout), 3);
    const auto r = random_vec(static_cast<size_t>(batch) * d.oh * d.ow * cout, 4);
    std::vector<float> y(r.size());
    auto f = [&] {
      kn::conv3x3_forward(y.data(), x.data(), w.data(), b.data(), d, batch, false);
      return Eval{dot(y.data(), r), 0};
    };
    std::vector<float> dx(x.size()), dw(w.size(), 0.0f), db(b.size(), 0.0f);
    kn::ConvWorkspace ws(d, batch);
    kn::conv3x3_backward_input(dx.data(), r.data(), w.data(), d, batch, ws);
    kn::conv3x3_backward_weight(dw.data(), db.data(), x.data(), r.data(), d, batch, ws);
    const std::string s = " stride " + std::to_string(stride);
    check("conv dx" + s, x.data(), dx.data(), x.size(), f, 1e-2);
    check("conv dw" + s, w.data(), dw.data(), w.size(), f, 1e-2);
    check("conv db" + s, b.data(), db.data(), b.size(), f, 1e-2);

    // The u8 first layer: weight and bias gradients (no input gradient).
    const auto x8 = random_u8(x.size(), 5);
    auto f8 = [&] {
      kn::conv3x3_forward_u8(y.data(), x8.data(), w.data(), b.data(), d, batch, false);
      return Eval{dot(y.data(), r), 0};
    };
    std::fill(dw.begin(), dw.end(), 0.0f);
    std::fill(db.begin(), db.end(), 0.0f);
    kn::conv3x3_backward_weight_u8(dw.data(), db.data(), x8.data(), r.data(), d, batch, ws);
    check("conv u8 dw" + s, w.data(), dw.data(), w.size(), f8, 1e-2);
    check("conv u8 db" + s, b.data(), db.data(), b.size(), f8, 1e-2);
  }
}

TEST(GradCheck, Linear) {
  const int batch = 3, k = 37, n = 11;
  auto x = random_vec(batch * k, 1), w = random_vec(n * k, 2, 0.3f), b = random_vec(n, 3);
  const auto r = random_vec(batch * n, 4);
  std::vector<float> y(r.size());
  auto f = [&] {
    kn::linear_forward(y.data(), x.data(), w.data(), b.data(), batch, k, n);
    return Eval{dot(y.data(), r), 0};
  };
  std::vector<float> dx(x.size()), dw(w.size(), 0.0f), db(n, 0.0f);
  kn::linear_backward(dx.data(), dw.data(), db.data(), r.data(), x.data(), w.data(), batch, k, n);
  check("linear dx", x.data(), dx.data(), x.size(), f, 1e-2);
  check("linear dw", w.data(), dw.data(), w.size(), f, 1e-2);
  check("linear db", b.data(), db.data(), b.size(), f, 1e-2);
}

TEST(GradCheck, LayerNormTanhRelu) {
  const int batch = 3, n = 17;
  auto x = random_vec(batch * n, 1, 2.0f), gamma = random_vec(n, 2), beta = random_vec(n, 3);
  const auto r = random_vec(batch * n, 4);
  std::vector<float> y(r.size()), mean(batch), rstd(batch);
  auto f = [&] {
    kn::layernorm_forward(y.data(), mean.data(), rstd.data(), x.data(), gamma.data(), beta.data(),
                          batch, n);
    return Eval{dot(y.data(), r), 0};
  };
  f();
  std::vector<float> dx(x.size()), dg(n, 0.0f), dbt(n, 0.0f);
  kn::layernorm_backward(dx.data(), dg.data(), dbt.data(), r.data(), x.data(), mean.data(),
                         rstd.data(), gamma.data(), batch, n);
  check("layernorm dx", x.data(), dx.data(), x.size(), f, 1e-2);
  check("layernorm dgamma", gamma.data(), dg.data(), n, f, 1e-2);
  check("layernorm dbeta", beta.data(), dbt.data(), n, f, 1e-2);

  auto ft = [&] {
    kn::tanh_forward(y.data(), x.data(), x.size());
    return Eval{dot(y.data(), r), 0};
  };
  ft();
  kn::tanh_backward(dx.data(), r.data(), y.data(), x.size());
  check("tanh dx", x.data(), dx.data(), x.size(), ft, 1e-3);

  auto fr = [&] {
    kn::relu_forward(y.data(), x.data(), x.size());
    return Eval{dot(y.data(), r), relu_hash(0, y.data(), y.size())};
  };
  fr();
  kn::relu_backward(dx.data(), r.data(), y.data(), x.size());
  check("relu dx", x.data(), dx.data(), x.size(), fr, 1e-3);
}

TEST(GradCheck, MseAndMin) {
  const size_t n = 13;
  auto p = random_vec(n, 1), t = random_vec(n, 2), a = random_vec(n, 3), b = random_vec(n, 4);
  std::vector<float> dp(n, 0.0f);
  auto f = [&] { return Eval{kn::mse_loss(nullptr, p.data(), t.data(), n, 3.0f) * 3.0, 0}; };
  kn::mse_loss(dp.data(), p.data(), t.data(), n, 3.0f);
  check("mse dpred", p.data(), dp.data(), n, f, 1e-3);

  const auto r = random_vec(n, 5);
  std::vector<float> o(n), da(n, 0.0f), db(n, 0.0f);
  auto fm = [&] {
    kn::min_forward(o.data(), a.data(), b.data(), n);
    uint64_t h = 0;
    for (size_t i = 0; i < n; ++i) h = h * 3 + (a[i] <= b[i]);
    return Eval{dot(o.data(), r), h};
  };
  kn::min_backward(da.data(), db.data(), r.data(), a.data(), b.data(), n);
  check("min da", a.data(), da.data(), n, fm, 1e-3);
  check("min db", b.data(), db.data(), n, fm, 1e-3);
}

// The l2 ablation's normalised MSE: d loss / d pred through the row normalisation, against
// central differences (target held fixed: it is behind a stop-gradient). Rows of tanh-like
// size as the trunk's outputs, one much shorter row so the 1 / |p| factor is exercised.
TEST(GradCheck, NormalizedMse) {
  const int rows = 4, cols = 7;
  const size_t n = static_cast<size_t>(rows) * cols;
  auto p = random_vec(n, 11), t = random_vec(n, 12);
  for (int j = 0; j < cols; ++j) p[2 * cols + j] *= 0.05f;
  std::vector<float> dp(n, 0.0f);
  auto f = [&] {
    return Eval{kn::normalized_mse_loss(nullptr, p.data(), t.data(), rows, cols, 2.5f) * 2.5, 0};
  };
  kn::normalized_mse_loss(dp.data(), p.data(), t.data(), rows, cols, 2.5f);
  check("normalized mse dpred", p.data(), dp.data(), n, f, 1e-3, static_cast<int>(n));
}

// Encoder (u8 pixels) -> trunk -> MLP, every parameter block checked through the whole chain.
TEST(GradCheck, EncoderTrunkMlp) {
  const int batch = 2;
  ParamStore ps;
  const Encoder enc(ps, {20, 22, 9, 8, 4});  // 20x22 -> 9x10 -> 7x8 -> 5x6 -> 3x4
  const Trunk trunk(ps, enc.out_dim(), 6);
  const Mlp mlp(ps, trunk.width(), 16, 3);
  ps.finalize();
  enc.init(ps, 1, 0);
  trunk.init(ps, 1, 10);
  mlp.init(ps, 1, 20);
  // Non-zero biases so every bias gradient is exercised away from symmetric points.
  for (const auto& c : enc.convs()) {
    const auto bias = random_vec(static_cast<size_t>(c.dims.cout), 30, 0.1f);
    std::copy(bias.begin(), bias.end(), ps.param(c.b));
  }
  const auto obs = random_u8(static_cast<size_t>(batch) * 20 * 22 * 9, 7);
  const auto r = random_vec(static_cast<size_t>(batch) * 3, 8);
  Encoder::Acts ea(enc, batch);
  Trunk::Acts ta(trunk, batch);
  Mlp::Acts ma(mlp, batch);
  auto f = [&] {
    const float* h = enc.forward(ps, ea, obs.data(), batch);
    const float* z = trunk.forward(ps, ta, h, batch);
    const float* q = mlp.forward(ps, ma, z, batch);
    uint64_t pat = 0;
    for (const auto& a : ea.a) pat = relu_hash(pat, a.data(), static_cast<size_t>(batch) * (a.size() / batch));
    pat = relu_hash(pat, ma.h1.data(), static_cast<size_t>(batch) * 16);
    pat = relu_hash(pat, ma.h2.data(), static_cast<size_t>(batch) * 16);
    return Eval{dot(q, r), pat};
  };
  f();
  ps.zero_grad();
  std::vector<float> dz(static_cast<size_t>(batch) * trunk.width());
  std::vector<float> dh(static_cast<size_t>(batch) * enc.out_dim());
  mlp.backward(ps, ma, r.data(), dz.data());
  trunk.backward(ps, ta, dz.data(), dh.data());
  enc.backward(ps, ea, dh.data());
  auto block = [&](const std::string& what, size_t off, size_t n, double h) {
    check(what, ps.param(off), ps.grad(off), n, f, h, 12, 3e-2);
  };
  for (size_t i = 0; i < enc.convs().size(); ++i) {
    const auto& c = enc.convs()[i];
    block("conv" + std::to_string(i) + " w", c.w, static_cast<size_t>(9) * c.dims.cin * c.dims.cout, 1e-3);
    block("conv" + std::to_string(i) + " b", c.b, static_cast<size_t>(c.dims.cout), 1e-3);
  }
  block("trunk w", trunk.fc().w, static_cast<size_t>(trunk.in_dim()) * trunk.width(), 1e-3);
  block("trunk b", trunk.fc().b, static_cast<size_t>(trunk.width()), 1e-3);
  block("trunk gamma", trunk.gamma(), static_cast<size_t>(trunk.width()), 1e-3);
  block("trunk beta", trunk.beta(), static_cast<size_t>(trunk.width()), 1e-3);
  for (int l = 0; l < 3; ++l) {
    const Linear& lin = mlp.layer(l);
    block("mlp" + std::to_string(l) + " w", lin.w, static_cast<size_t>(lin.in) * lin.out, 1e-3);
    block("mlp" + std::to_string(l) + " b", lin.b, static_cast<size_t>(lin.out), 1e-3);
  }
}

}  // namespace
}  // namespace hands::learn
