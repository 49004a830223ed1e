// The ResNet-18 policy (learn/nn/resnet.hpp): layout and init, a finite-difference check of the
// whole network's loss gradient (training and evaluation BatchNorm), bit-identical training
// steps for 1 and 2 threads and for the ISA tables within rounding, and the golden step against
// the PyTorch implementation of tools/golden/resnet_policy.py (tests/data/golden_resnet).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/npy.hpp"
#include "learn/nn/resnet.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::learn {
namespace {

namespace kn = hands::kernels;
using test::random_u8;
using test::random_vec;

ResNetPolicyConfig small_config() {
  ResNetPolicyConfig c;
  c.height = 20;
  c.width = 18;
  c.base_width = 4;
  c.feature_dim = 6;
  c.proprio_dim = 3;
  c.hidden = {5, 7};
  c.action_dim = 2;
  return c;
}

TEST(ResNetPolicy, TorchvisionLayoutAt84) {
  ResNetPolicy net(ResNetPolicyConfig{});
  const auto& cb = net.convbns();
  ASSERT_EQ(cb.size(), 20u);  // stem + 8 blocks x 2 + 3 downsamples
  EXPECT_EQ(cb[0].dims.oh, 42);
  EXPECT_EQ(net.blocks().size(), 8u);
  EXPECT_EQ(cb[static_cast<size_t>(net.blocks().back().c2)].dims.oh, 3);  // CUBE.md §6: 3x3
  EXPECT_EQ(cb[static_cast<size_t>(net.blocks().back().c2)].dims.cout, 512);
  size_t conv_params = 0;
  for (const auto& t : net.tensors()) {
    if (t.kind == ResNetPolicy::Tensor::conv) conv_params += net.to_torch(t).size();
  }
  EXPECT_EQ(conv_params, 11166912u);  // torchvision resnet18's convolution weights
  // Counted by hand from the map sizes 42, 21, 11, 6, 3: stem 16.60 M, stage 1 65.03 M, stage 2
  // 63.41 M, stage 3 75.50 M, stage 4 75.50 M multiply-adds per sample.
  EXPECT_NEAR(net.conv_macs() / 1e6, 296.0576, 1e-4);
  EXPECT_NEAR(net.conv1_macs() / 1e6, 16.595712, 1e-6);
  EXPECT_THROW(ResNetPolicy(ResNetPolicyConfig{.height = 4}), Error);
}

TEST(ResNetPolicy, OrthogonalInit) {
  ResNetPolicy net(small_config());
  net.init(5);
  for (const auto& t : net.tensors()) {
    if (t.kind != ResNetPolicy::Tensor::conv && t.name.find("linear") == std::string::npos &&
        t.name.find("mlp") == std::string::npos && t.name.find("action_net.weight") == std::string::npos) {
      continue;
    }
    if (t.shape.size() < 2) continue;
    const std::vector<float> w = net.to_torch(t);
    const int64_t rows = t.shape[0], cols = static_cast<int64_t>(w.size()) / rows;
    const double gain = t.name == "action_net.weight" ? 0.01 : std::sqrt(2.0);
    // Orthonormal rows (rows <= cols) or columns, times the gain.
    const bool by_rows = rows <= cols;
    const int64_t n = by_rows ? rows : cols, m = by_rows ? cols : rows;
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j <= i; ++j) {
        double s = 0.0;
        for (int64_t k = 0; k < m; ++k) {
          const size_t a = by_rows ? static_cast<size_t>(i * cols + k) : static_cast<size_t>(k * cols + i);
          const size_t b = by_rows ? static_cast<size_t>(j * cols + k) : static_cast<size_t>(k * cols + j);
          s += static_cast<double>(w[a]) * w[b];
        }
        EXPECT_NEAR(s, i == j ? gain * gain : 0.0, 1e-5) << t.name;
      }
  }
  for (const auto& t : net.tensors()) {
    const std::vector<float> v = net.to_torch(t);
    const bool ends_bias = t.name.size() > 5 && t.name.compare(t.name.size() - 5, 5, ".bias") == 0;
    if (ends_bias || t.name == "log_std" || t.name.find("running_mean") != std::string::npos) {
      for (float x : v) EXPECT_EQ(x, 0.0f) << t.name;
    }
    if (t.name.find("running_var") != std::string::npos) {
      for (float x : v) EXPECT_EQ(x, 1.0f) << t.name;
    }
  }
}

struct Batch {
  std::vector<uint8_t> obs;
  std::vector<float> proprio, actions;
};

Batch make_batch(const ResNetPolicyConfig& c, int batch, uint64_t s) {
  Batch b;
  b.obs = random_u8(static_cast<size_t>(batch) * c.height * c.width * 3, s);
  b.proprio = random_vec(static_cast<size_t>(batch) * c.proprio_dim, s + 1);
  b.actions = random_vec(static_cast<size_t>(batch) * c.action_dim, s + 2);
  return b;
}

// Hash of every ReLU / max-pool decision of the last forward.
uint64_t decisions(const ResNetPolicy::Acts& a, int batch) {
  uint64_t h = 1469598103934665603ull;
  for (const auto& y : a.y)
    for (size_t i = 0; i < y.size(); ++i) h = (h ^ (y[i] > 0.0f ? 2u : 1u)) * 1099511628211ull;
  for (size_t i = 0; i < a.pool_arg.size() && batch > 0; ++i)
    h = (h ^ static_cast<uint64_t>(a.pool_arg[i])) * 1099511628211ull;
  return h;
}

TEST(ResNetPolicy, FiniteDifferencesOfTheLoss) {
  const ResNetPolicyConfig cfg = small_config();
  const int batch = 3;
  const Batch b = make_batch(cfg, batch, 40);
  for (bool train : {true, false}) {
    SCOPED_TRACE(train ? "train" : "eval");
    ResNetPolicy net(cfg);
    net.init(3);
    // Non-default BatchNorm affine parameters, running statistics and log-std.
    for (const auto& t : net.tensors()) {
      if (t.kind == ResNetPolicy::Tensor::conv || t.shape.size() != 1) continue;
      std::vector<float> v = random_vec(net.to_torch(t).size(), 41 + t.off, 0.3f);
      if (t.name.find("bn") != std::string::npos && t.name.find(".weight") != std::string::npos) {
        for (float& x : v) x += 1.0f;
      }
      if (t.name.find("running_var") != std::string::npos) {
        for (float& x : v) x = 1.0f + x;
      }
      if (t.name.find("downsample.1.weight") != std::string::npos) {
        for (float& x : v) x += 1.0f;
      }
      net.from_torch(t, v.data());
    }
    const std::vector<float> running0 = net.running();
    ResNetPolicy::Acts acts(net, batch);
    net.params().zero_grad();
    net.forward(acts, b.obs.data(), b.proprio.data(), batch, train);
    const uint64_t base = decisions(acts, batch);
    net.backward(acts, b.actions.data());
    const std::vector<float> grad(net.params().grads(), net.params().grads() + net.params().size());
    auto loss_at = [&](uint64_t& pattern) {
      net.running() = running0;
      net.forward(acts, b.obs.data(), b.proprio.data(), batch, train);
      pattern = decisions(acts, batch);
      return net.loss(acts, b.actions.data()).loss;
    };
    int checked = 0, skipped = 0;
    for (const auto& t : net.tensors()) {
      if (t.running) continue;
      size_t n = 1;
      for (int64_t s : t.shape) n *= static_cast<size_t>(s);
      double scale = 0.0;
      for (size_t i = 0; i < n; ++i) scale = std::max(scale, std::fabs(double(grad[t.off + i])));
      for (int s = 0; s < 3; ++s) {
        const size_t i = t.off + (static_cast<size_t>(s) * 7919 + 1) % n;
        float& p = net.params().params()[i];
        const float saved = p;
        // A step that flips a ReLU or a max-pool decision anywhere is retried 10x smaller.
        bool ok = false;
        double lp = 0, lm = 0, h = 3e-3 * std::max(0.1, std::fabs(double(saved)));
        for (int tries = 0; tries < 2 && !ok; ++tries, h *= 0.1) {
          uint64_t pp = 0, pm = 0;
          p = saved + static_cast<float>(h);
          lp = loss_at(pp);
          p = saved - static_cast<float>(h);
          lm = loss_at(pm);
          p = saved;
          ok = pp == base && pm == base;
          if (ok) break;
        }
        if (!ok) {
          ++skipped;
          continue;
        }
        // The difference is of fp32 losses: their rounding (~1e-7 relative) over the step.
        const double num = (lp - lm) / (2 * h);
        EXPECT_NEAR(num, grad[i], 2e-3 * scale + 3e-2 * std::fabs(num) + 4e-7 * std::fabs(lp) / h)
            << t.name << " @" << i - t.off << " step " << h;
        ++checked;
      }
    }
    EXPECT_GT(checked, 120) << skipped << " skipped at kinks";
  }
}

// One training step (zero grads, forward in training mode, backward, Adam) from the network's
// initial state or from another step's result; returns the gradients, the state after Adam
// (parameters, moments, step count, running statistics) and the mean.
struct StepOut {
  std::vector<float> params, grads, m, v, mu, running;
  int64_t adam_step = 0;
  std::vector<ResNetPolicy::Tensor> tensors;
};

constexpr double kLr = 1e-3, kEps = 1e-8;

StepOut step(const ResNetPolicyConfig& cfg, const Batch& b, int batch, const kn::Table& k,
             const StepOut* from = nullptr) {
  ResNetPolicy net(cfg);
  net.init(9);
  if (from) {
    ParamStore& ps = net.params();
    std::copy(from->params.begin(), from->params.end(), ps.params());
    std::copy(from->m.begin(), from->m.end(), ps.adam_m());
    std::copy(from->v.begin(), from->v.end(), ps.adam_v());
    ps.set_step(from->adam_step);
    net.running() = from->running;
  }
  ResNetPolicy::Acts acts(net, batch);
  StepOut o;
  net.params().zero_grad();
  net.forward(acts, b.obs.data(), b.proprio.data(), batch, true, k);
  net.backward(acts, b.actions.data(), k);
  o.grads.assign(net.params().grads(), net.params().grads() + net.params().size());
  net.params().adam_step(kn::AdamConfig{.lr = kLr, .eps = kEps}, k);
  ParamStore& ps = net.params();
  o.params.assign(ps.params(), ps.params() + ps.size());
  o.m.assign(ps.adam_m(), ps.adam_m() + ps.size());
  o.v.assign(ps.adam_v(), ps.adam_v() + ps.size());
  o.adam_step = ps.step();
  o.mu = acts.mu;
  o.running = net.running();
  o.tensors = net.tensors();
  return o;
}

TEST(ResNetPolicy, ThreadCountDoesNotChangeATrainingStep) {
  ResNetPolicyConfig cfg = small_config();
  cfg.height = cfg.width = 36;
  cfg.base_width = 16;
  const int batch = 19;
  const Batch b = make_batch(cfg, batch, 50);
  StepOut one, two;
  {
    test::Threads limit(1);
    one = step(cfg, b, batch, kn::table());
    one = step(cfg, b, batch, kn::table(), &one);
  }
  {
    test::Threads limit(2);
    two = step(cfg, b, batch, kn::table());
    two = step(cfg, b, batch, kn::table(), &two);
  }
  EXPECT_EQ(one.params, two.params);
  EXPECT_EQ(one.grads, two.grads);
  EXPECT_EQ(one.mu, two.mu);
  EXPECT_EQ(one.running, two.running);
}

// Gradients of one step from the same state on two kernel tables: they differ by summation
// order only. Each kernel is checked against fp64 with a gamma_n * sum|terms| bound in
// test_resnet_kernels.cpp; through the whole network the two tables' gradients differ by at most
// 1.2e-5 of each tensor's largest gradient, at -O3 (release) and -O0 (the debug preset) alike
// (measured on Zen 5, AVX-512 and AVX2 tables, batch 6 at 36 x 36, first and second step; the
// test prints it). 1e-4 leaves an 8x margin and is still 10x below what a real defect does (a
// lost term of a weight-gradient sum over the batch's positions, a wrong index or a missed
// residual moves a gradient by >= 1e-3 of its tensor's largest).
// Returns the largest err / gmax over the tensors.
double expect_same_gradients(const StepOut& ref, const StepOut& got) {
  double worst = 0.0;
  for (const auto& t : ref.tensors) {
    if (t.running) continue;
    size_t n = 1;
    for (int64_t s : t.shape) n *= static_cast<size_t>(s);
    double gmax = 0.0, err = 0.0;
    for (size_t i = 0; i < n; ++i) {
      gmax = std::max(gmax, std::fabs(double(ref.grads[t.off + i])));
      err = std::max(err, std::fabs(double(got.grads[t.off + i]) - ref.grads[t.off + i]));
    }
    EXPECT_LE(err, 1e-4 * gmax + 1e-9) << t.name;
    worst = std::max(worst, err / (gmax + 1e-30));
  }
  return worst;
}

// Adam is ill-conditioned near g = 0, so two tables whose gradients differ by summation order
// (dg, a few 1e-6 of the largest) can move a parameter apart by far more than its own rounding.
// From the common state (m0, v0, step t) PyTorch's update is U(g) = a m / (c sqrt(v) + eps) with
// m = b1 m0 + (1 - b1) g, v = b2 v0 + (1 - b2) g^2, a = lr / (1 - b1^t), c = 1 / sqrt(1 - b2^t).
// At step 1 U = lr g / (|g| + eps), whose slope is 1 / eps = 1e8 at g = 0; at step 2 m can
// cancel (g of the other sign than m0) while v does not, and dU / dg ~ a (1 - b1) / (c sqrt(v))
// reaches ~400 here. So the bound is what exact arithmetic makes of the measured gradient
// difference, |U(g_got) - U(g_ref)| in double, plus each side's float rounding of the update
// (about ten operations of relative u each, on the uncancelled terms: 16 u a (b1 |m0| +
// (1 - b1) |g|) / (c sqrt(v) + eps), both sides) and of p - U (u |p| each). That amplification,
// not summation order, is why two whole steps of two tables differed by up to 5e-5 of the
// largest gradient (more than 1e-4 at -O0): comparing the second step's gradients measured how
// far Adam had moved near-zero-gradient parameters apart. Hence this check of the update and
// the second step compared from one common state.
// Returns the largest err / bound.
double expect_same_adam_update(const StepOut* start, const StepOut& ref, const StepOut& got) {
  constexpr double u = 0x1p-24, b1 = 0.9, b2 = 0.999;
  const double t = double(start ? start->adam_step + 1 : 1);
  const double a = kLr / (1 - std::pow(b1, t)), c = 1 / std::sqrt(1 - std::pow(b2, t));
  size_t worst = 0;
  double worst_ratio = 0;
  for (size_t i = 0; i < ref.params.size(); ++i) {
    const double m0 = start ? start->m[i] : 0.0, v0 = start ? start->v[i] : 0.0;
    auto update = [&](double g) {
      const double m = b1 * m0 + (1 - b1) * g, v = b2 * v0 + (1 - b2) * g * g;
      return a * m / (c * std::sqrt(v) + kEps);
    };
    auto scale = [&](double g) {  // the update without cancellation in m
      return a * (b1 * std::fabs(m0) + (1 - b1) * std::fabs(g)) / (c * std::sqrt(b2 * v0 + (1 - b2) * g * g) + kEps);
    };
    const double gr = ref.grads[i], gg = got.grads[i];
    const double pmax = std::max(std::fabs(double(ref.params[i])), std::fabs(double(got.params[i])));
    const double bound = std::fabs(update(gg) - update(gr)) * (1 + 1e-3) +
                         16 * u * (scale(gr) + scale(gg)) + 2 * u * pmax + 1e-30;
    const double err = std::fabs(double(got.params[i]) - ref.params[i]);
    if (err / bound > worst_ratio) worst_ratio = err / bound, worst = i;
  }
  EXPECT_LE(worst_ratio, 1.0) << "parameter " << worst << ": " << got.params[worst] << " vs " << ref.params[worst]
                              << ", gradients " << got.grads[worst] << " vs " << ref.grads[worst];
  return worst_ratio;
}

TEST(ResNetPolicy, SimdTablesMatchTheReferenceStep) {
  ResNetPolicyConfig cfg = small_config();
  cfg.height = cfg.width = 36;
  cfg.base_width = 16;
  const int batch = 6;
  const Batch b = make_batch(cfg, batch, 60);
  const StepOut ref = step(cfg, b, batch, kn::table_for(kn::Isa::reference));
  for (kn::Isa isa : test::simd_isas()) {
    SCOPED_TRACE(kn::isa_name(isa));
    const StepOut got = step(cfg, b, batch, kn::table_for(isa));
    SCOPED_TRACE("first step");
    const double g1 = expect_same_gradients(ref, got), u1 = expect_same_adam_update(nullptr, ref, got);
    EXPECT_LT(test::max_err(got.mu, ref.mu, 1e-5, 1e-4), 1.0);
    EXPECT_LT(test::max_err(got.running, ref.running, 1e-5, 1e-4), 1.0);
    // A second step of both tables from the SIMD table's state after the first (its Adam
    // moments, step count and running statistics): summation order again.
    const StepOut ref2 = step(cfg, b, batch, kn::table_for(kn::Isa::reference), &got);
    const StepOut got2 = step(cfg, b, batch, kn::table_for(isa), &got);
    SCOPED_TRACE("second step");
    const double g2 = expect_same_gradients(ref2, got2), u2 = expect_same_adam_update(&got, ref2, got2);
    std::printf("%s vs reference: gradients off by at most %.2g / %.2g of their tensor's largest (steps 1 / 2, "
                "bound 1e-4), Adam updates at %.4f / %.4f of their bound\n",
                kn::isa_name(isa), g1, g2, u1, u2);
    EXPECT_LT(test::max_err(got2.mu, ref2.mu, 1e-5, 1e-4), 1.0);
    EXPECT_LT(test::max_err(got2.running, ref2.running, 1e-5, 1e-4), 1.0);
  }
}

// ---- bf16 ---------------------------------------------------------------------------------------

#define SKIP_WITHOUT_BF16()                                     \
  if (!kn::isa_supported(kn::Isa::avx512bf16))                  \
  GTEST_SKIP() << "this CPU has no AVX512_BF16: no bf16 ResNet kernels"

TEST(ResNetPolicyBf16, ThreadCountDoesNotChangeATrainingStep) {
  SKIP_WITHOUT_BF16();
  ResNetPolicyConfig cfg = small_config();
  cfg.height = cfg.width = 36;
  cfg.base_width = 16;
  cfg.precision = kn::Precision::bf16;
  const int batch = 19;  // odd: the weight gradients' last image pair has one image
  const Batch b = make_batch(cfg, batch, 51);
  const kn::Table& k = kn::table_for(kn::Isa::avx512bf16);
  StepOut one, two;
  {
    test::Threads limit(1);
    one = step(cfg, b, batch, k);
    one = step(cfg, b, batch, k, &one);
  }
  {
    test::Threads limit(2);
    two = step(cfg, b, batch, k);
    two = step(cfg, b, batch, k, &two);
  }
  EXPECT_EQ(one.params, two.params);
  EXPECT_EQ(one.grads, two.grads);
  EXPECT_EQ(one.mu, two.mu);
  EXPECT_EQ(one.running, two.running);
}

// One forward (training BatchNorm) and backward from the same init in fp32, in bf16, and in fp32
// with every parameter moved by a relative 2^-8 r (r uniform in [-1, 1], the size of one bf16
// rounding). At this init (random targets, head gain 0.01) the gradients are sensitive: the
// perturbed fp32 run alone moves them by up to ~60 % (relative L2 of a tensor). So the test is
// self-calibrated: bf16 (whose operands each move by up to 2^-8, in every product) may move each
// tensor's gradient and the mean by at most 2x what the 2^-8 weight perturbation does, + 2 %;
// an indexing or pairing error moves them by O(1). Measured: bf16 0.43, the perturbation 0.59
// (worst tensor), mean 0.015 both.
TEST(ResNetPolicyBf16, ForwardAndBackwardStayWithinTheRoundingSensitivity) {
  SKIP_WITHOUT_BF16();
  ResNetPolicyConfig cfg = small_config();
  cfg.height = cfg.width = 36;
  cfg.base_width = 16;
  const int batch = 8;
  const Batch b = make_batch(cfg, batch, 52);
  const kn::Table& k = kn::table_for(kn::Isa::avx512bf16);
  std::vector<float> grads[3], mu[3];
  std::vector<ResNetPolicy::Tensor> tensors;
  for (int v = 0; v < 3; ++v) {
    ResNetPolicyConfig c = cfg;
    c.precision = v == 1 ? kn::Precision::bf16 : kn::Precision::fp32;
    ResNetPolicy net(c);
    net.init(9);
    if (v == 2) {
      const auto r = random_vec(net.params().size(), 77);
      for (size_t i = 0; i < net.params().size(); ++i) net.params().params()[i] *= 1.0f + 0x1p-8f * r[i];
    }
    ResNetPolicy::Acts acts(net, batch);
    net.params().zero_grad();
    net.forward(acts, b.obs.data(), b.proprio.data(), batch, true, k);
    net.backward(acts, b.actions.data(), k);
    grads[v].assign(net.params().grads(), net.params().grads() + net.params().size());
    mu[v] = acts.mu;
    tensors = net.tensors();
  }
  EXPECT_NE(mu[0], mu[1]);
  // Relative L2 distance of x[v] from x[0] over [off, off + n).
  auto dist = [](const std::vector<float>* x, int v, size_t off, size_t n) {
    double e = 0.0, m = 0.0;
    for (size_t i = off; i < off + n; ++i) {
      e += (double(x[v][i]) - x[0][i]) * (double(x[v][i]) - x[0][i]);
      m += double(x[0][i]) * x[0][i];
    }
    return std::sqrt(e / (m + 1e-300));
  };
  const double mu16 = dist(mu, 1, 0, mu[0].size()), mu_p = dist(mu, 2, 0, mu[0].size());
  EXPECT_LE(mu16, 2.0 * mu_p + 0.02) << "mean";
  double worst16 = 0.0, worst_p = 0.0;
  for (const auto& t : tensors) {
    if (t.running) continue;
    size_t n = 1;
    for (int64_t s : t.shape) n *= static_cast<size_t>(s);
    const double e16 = dist(grads, 1, t.off, n), ep = dist(grads, 2, t.off, n);
    EXPECT_LE(e16, 2.0 * ep + 0.02) << t.name << " (perturbed fp32: " << ep << ")";
    worst16 = std::max(worst16, e16);
    worst_p = std::max(worst_p, ep);
  }
  std::printf("bf16 vs fp32 step: mean off by %.3g (2^-8 weight perturbation: %.3g), gradients by at "
              "most %.3g per tensor (perturbation: %.3g), relative L2\n",
              mu16, mu_p, worst16, worst_p);
}

TEST(ResNetPolicyBf16, RefusedOnTablesWithoutBf16) {
  ResNetPolicyConfig cfg = small_config();
  cfg.precision = kn::Precision::bf16;
  ResNetPolicy net(cfg);
  ResNetPolicy::Acts acts(net, 2);
  const Batch b = make_batch(cfg, 2, 53);
  for (kn::Isa isa : {kn::Isa::reference, kn::Isa::avx2, kn::Isa::avx512}) {
    if (!kn::isa_supported(isa)) continue;
    EXPECT_THROW(net.forward(acts, b.obs.data(), b.proprio.data(), 2, true, kn::table_for(isa)), Error)
        << kn::isa_name(isa);
  }
}

// ---- golden -------------------------------------------------------------------------------------

const std::string kDir = std::string(HANDS_SOURCE_DIR) + "/tests/data/golden_resnet/";

std::vector<float> load(const std::string& sub, const std::string& name) {
  return read_npy(kDir + sub + "/" + name + ".npy").f32(name);
}

void run_golden(const kn::Table& k) {
  const std::vector<float> meta = load("input", "meta");
  ASSERT_GE(meta.size(), 9u);
  const int batch = static_cast<int>(meta[0]);
  ResNetPolicyConfig cfg;
  cfg.height = static_cast<int>(meta[1]);
  cfg.width = static_cast<int>(meta[2]);
  cfg.base_width = static_cast<int>(meta[3]);
  cfg.feature_dim = static_cast<int>(meta[4]);
  cfg.proprio_dim = static_cast<int>(meta[5]);
  cfg.action_dim = static_cast<int>(meta[6]);
  const double lr = meta[7];
  cfg.entropy_coef = static_cast<double>(meta[8]);
  cfg.hidden.clear();
  for (size_t i = 9; i < meta.size(); ++i) cfg.hidden.push_back(static_cast<int>(meta[i]));
  ResNetPolicy net(cfg);
  for (const auto& t : net.tensors()) {
    const std::vector<float> v = load("input", t.name);
    ASSERT_EQ(v.size(), net.to_torch(t).size()) << t.name;
    net.from_torch(t, v.data());
  }
  const std::vector<uint8_t> obs = read_npy(kDir + "input/obs.npy").u8("obs");
  const std::vector<float> proprio = load("input", "proprio"), actions = load("input", "actions");
  ResNetPolicy::Acts acts(net, batch);
  net.params().zero_grad();
  net.forward(acts, obs.data(), proprio.data(), batch, true, k);
  const std::vector<float> mu(acts.mu.begin(), acts.mu.begin() + batch * cfg.action_dim);
  const ResNetPolicy::Loss l = net.backward(acts, actions.data(), k);
  net.params().adam_step(kn::AdamConfig{.lr = lr}, k);

  // Tolerances (both sides float32, different summation orders; measured values printed below):
  // - mean and losses: relative 1e-4 of the largest |value| (20 layers of sums of up to 4608
  //   terms, each BatchNorm dividing by a batch standard deviation that amplifies the relative
  //   rounding of its input's deviations);
  // - gradients: 1e-4 of the tensor's largest |gradient| (the backward sums over the batch and
  //   pixels through the same 20 BatchNorms);
  // - parameters after Adam's first step, -lr s(g) with s(g) = g / (|g| + eps) (about +-lr
  //   whatever |g|): lr |s(g_ours) - s(g_torch)| (how far the gradients' step directions differ,
  //   which matters only for |g| within a few eps of zero) + 2.5e-7 of fp32 rounding (two ulps
  //   at |p| = 1.5); elements where the first term exceeds 1e-6 are counted;
  // - running statistics: 1e-5 relative to |value| + the tensor's max |value| (a batch mean
  //   and variance blended with momentum 0.1; a channel mean near zero is the difference of
  //   terms of the tensor's scale).
  const std::vector<float> mu_want = load("expected", "mu");
  const std::vector<float> losses = load("expected", "losses");
  double mu_max = 0.0, mu_err = 0.0;
  for (float v : mu_want) mu_max = std::max(mu_max, std::fabs(double(v)));
  for (size_t i = 0; i < mu.size(); ++i) mu_err = std::max(mu_err, std::fabs(double(mu[i]) - mu_want[i]));
  EXPECT_LE(mu_err, 1e-4 * mu_max);
  const double got_l[3] = {l.loss, l.nll, l.entropy};
  double loss_err = 0.0;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(got_l[i], losses[static_cast<size_t>(i)], 1e-4 * std::fabs(losses[static_cast<size_t>(i)]) + 1e-6);
    loss_err = std::max(loss_err, std::fabs(got_l[i] - losses[static_cast<size_t>(i)]) / std::fabs(losses[static_cast<size_t>(i)]));
  }
  double g_worst = 0.0, p_worst = 0.0, r_worst = 0.0;
  std::string g_where, p_where, r_where;
  int floor_steps = 0;
  for (const auto& t : net.tensors()) {
    const std::vector<float> want = load("expected", t.name);
    const std::vector<float> got = net.to_torch(t);
    ASSERT_EQ(got.size(), want.size()) << t.name;
    if (t.running) {
      double rmax = 0.0;  // a channel's mean near zero is only as precise as the tensor's scale
      for (float v : want) rmax = std::max(rmax, std::fabs(double(v)));
      for (size_t i = 0; i < got.size(); ++i) {
        const double e = std::fabs(double(got[i]) - want[i]) / (std::fabs(double(want[i])) + rmax);
        ASSERT_LE(e, 1e-5) << t.name << "[" << i << "] " << got[i] << " vs " << want[i];
        if (e > r_worst) r_worst = e, r_where = t.name;
      }
      continue;
    }
    const std::vector<float> g = net.to_torch(t, true);
    const std::vector<float> g_want = load("expected", "grad." + t.name);
    double gmax = 0.0;
    for (float v : g_want) gmax = std::max(gmax, std::fabs(double(v)));
    const double g_tol = 1e-4 * gmax + 1e-9;
    for (size_t i = 0; i < g.size(); ++i) {
      const double e = std::fabs(double(g[i]) - g_want[i]);
      ASSERT_LE(e, g_tol) << t.name << " grad[" << i << "] " << g[i] << " vs " << g_want[i];
      if (e / (gmax + 1e-30) > g_worst) g_worst = e / (gmax + 1e-30), g_where = t.name;
      // Adam's first step is -lr s(g), s(g) = g / (|g| + eps): the two sides' parameters may
      // differ by what their gradients' step directions differ, plus fp32 rounding.
      const double eps = 1e-8;
      const double s_got = g[i] / (std::fabs(double(g[i])) + eps);
      const double s_want = g_want[i] / (std::fabs(double(g_want[i])) + eps);
      const double allowed = lr * std::fabs(s_got - s_want) + 2.5e-7;
      const double pe = std::fabs(double(got[i]) - want[i]);
      ASSERT_LE(pe, allowed) << t.name << "[" << i << "] " << got[i] << " vs " << want[i] << ", grad "
                             << g[i] << " vs " << g_want[i];
      floor_steps += allowed > 1e-6;
      if (pe - (allowed - 2.5e-7) > p_worst) p_worst = pe - (allowed - 2.5e-7), p_where = t.name;
    }
  }
  // Evaluation mode after the step: the running statistics and the new parameters.
  net.forward(acts, obs.data(), proprio.data(), batch, false, k);
  const std::vector<float> ev_want = load("expected", "mu_eval");
  double ev_max = 0.0, ev_err = 0.0;
  for (float v : ev_want) ev_max = std::max(ev_max, std::fabs(double(v)));
  for (size_t i = 0; i < ev_want.size(); ++i) ev_err = std::max(ev_err, std::fabs(double(acts.mu[i]) - ev_want[i]));
  EXPECT_LE(ev_err, 1e-4 * ev_max);
  std::printf("%s: mean err %.2e of max, eval mean %.2e, loss rel %.2e, grad %.2e of the tensor's max (%s), "
              "param abs %.2e beyond the step-direction term (%s), running rel %.2e (%s), %d elements near g = 0\n",
              k.name, mu_err / mu_max, ev_err / ev_max, loss_err, g_worst, g_where.c_str(), p_worst,
              p_where.c_str(), r_worst, r_where.c_str(), floor_steps);
}

TEST(GoldenResNet, OneStepMatchesPyTorch) {
  run_golden(kn::table_for(kn::Isa::reference));
  for (kn::Isa isa : test::simd_isas()) run_golden(kn::table_for(isa));
}

}  // namespace
}  // namespace hands::learn
