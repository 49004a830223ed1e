// DAC (learner=dac): the demonstrations file (round trip and every refusal), finite-difference
// checks of the discriminator objective with its gradient penalty (the closed-form double
// backward of learn::gradient_penalty), of the deterministic actor's and of the critic's
// objectives; the absorbing-state sampling; determinism for 1 and 2 threads; golden tests against
// independent PyTorch implementations of the discriminator step (tools/golden/dac_update.py) and
// of one whole update (tools/golden/dac_full_update.py), from committed data (no PyTorch needed).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/npy.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "learn/agents/dac.hpp"
#include "learn/replay/demos.hpp"
#include "learn/replay/replay.hpp"
#include "tools/interchange.hpp"

namespace hands::learn {

namespace {

namespace fs = std::filesystem;

// A directory of this process's own (tests of other trees run at the same time).
const fs::path& tmp_dir() {
  static const fs::path dir = [] {
    std::string tmpl = (fs::temp_directory_path() / "hands_dac_test_XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw Error("mkdtemp failed");
    return fs::path(tmpl);
  }();
  return dir;
}

DacConfig tiny(const std::string& preset) {
  DacConfig c = dac_preset(preset);
  c.height = c.width = 24;
  c.feature_dim = 6;
  c.actor_hidden = c.critic_hidden = 16;
  c.disc_hidden = 12;
  c.filters = 8;
  c.batch = 7;
  c.max_act_batch = 4;
  c.seed = 3;
  return c;
}

// Two envs, 30 steps each of random frames, proprioception, actions and rewards, 1-step
// transitions; env 0's first episode (steps 0..16) ends with a terminal observation at 16 (the
// task ended it, as a success), its second starts at 17; env 1's runs on.
std::unique_ptr<Replay> dac_replay(const DacConfig& a, const std::string& name) {
  ReplayConfig c;
  c.capacity = 200;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.cameras.size());
  c.height = a.height;
  c.width = a.width;
  c.proprio_dim = 6;
  c.action_dim = a.action_dim;
  c.nstep = 1;
  auto r = std::make_unique<Replay>(c, (tmp_dir() / name).string());
  Rng rng(5, 5);
  std::vector<uint8_t> frames(size_t(2) * c.cameras * 3 * c.height * c.width);
  std::vector<float> proprio(2 * 6), actions(2 * size_t(c.action_dim)), rewards(2);
  for (int t = 0; t < 30; ++t) {
    for (auto& v : frames) v = static_cast<uint8_t>(rng.next_u32() & 0xff);
    for (auto& v : proprio) v = rng.uniform() - 0.5f;
    for (auto& v : actions) v = 2.f * rng.uniform() - 1.f;
    for (auto& v : rewards) v = rng.uniform();
    const uint8_t first[2] = {uint8_t(t == 0 || t == 17), uint8_t(t == 0)};
    const uint8_t terminal[2] = {uint8_t(t == 16), 0};
    r->add(frames.data(), proprio.data(), actions.data(), rewards.data(), first, terminal);
  }
  return r;
}

Demos tiny_demos(const DacConfig& a) {
  Rng rng(11, 11);
  return random_demos(rng, {"h", "3"}, 5, 6, a.height, a.width, a.action_dim);
}

// Central differences of `objective` at the `top` largest-gradient coordinates of ps; skips
// coordinates at a ReLU kink (the two step sizes, or the one-sided differences, disagree) and
// gradients at fp32 noise. Returns how many were compared (as test_drq.cpp).
template <class Objective>
int compare_with_differences(ParamStore& ps, const std::vector<float>& g, int top, Objective objective,
                             const std::string& what, float h0 = 2e-3f) {
  std::vector<size_t> order(ps.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  const size_t k = std::min(order.size(), static_cast<size_t>(top));
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(k), order.end(),
                    [&](size_t a, size_t b) { return std::fabs(g[a]) > std::fabs(g[b]); });
  int compared = 0;
  const double base = objective();
  for (size_t j = 0; j < k; ++j) {
    const size_t i = order[j];
    if (std::fabs(g[i]) < 1e-4f) continue;
    float& p = ps.params()[i];
    const float p0 = p;
    double fd[2], up = 0, down = 0;
    const float hs[2] = {h0, h0 / 2};
    for (int h = 0; h < 2; ++h) {
      p = p0 + hs[h];
      up = objective();
      p = p0 - hs[h];
      down = objective();
      fd[h] = (up - down) / (2.0 * hs[h]);
    }
    p = p0;
    if (std::fabs(fd[0] - fd[1]) > 0.01 * std::fabs(fd[1]) + 1e-4) continue;
    const double forward = (up - base) / hs[1], backward = (base - down) / hs[1];
    if (std::fabs(forward - backward) > 0.01 * std::fabs(fd[1]) + 1e-3) continue;
    EXPECT_NEAR(g[i], fd[1], 0.03 * std::fabs(fd[1]) + 2e-4) << what << " index " << i;
    ++compared;
  }
  return compared;
}

void expect_error(const std::string& path, const std::string& needle) {
  try {
    (void)load_demos(path);
    ADD_FAILURE() << path << " loaded; expected an error containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

// ---- the demonstrations file --------------------------------------------------------------------

TEST(Demos, RoundTrip) {
  Rng rng(1, 2);
  Demos d = random_demos(rng, {"h", "3"}, 4, 5, 24, 24, 4);
  d.shift = "height-0.10";
  d.noise = 0.1;
  d.seed = 9;
  const std::string path = (tmp_dir() / "round.demos").string();
  save_demos(path, d);
  const Demos e = load_demos(path);
  EXPECT_EQ(e.task, d.task);
  EXPECT_EQ(e.shift, "height-0.10");
  EXPECT_EQ(e.cameras, d.cameras);
  EXPECT_EQ(e.lengths, d.lengths);
  EXPECT_EQ(e.terminal, d.terminal);
  EXPECT_EQ(e.success, d.success);
  EXPECT_EQ(e.frames, d.frames);
  EXPECT_EQ(e.actions, d.actions);
  EXPECT_EQ(e.seed, 9u);
  EXPECT_EQ(e.noise, 0.1);
  EXPECT_EQ(e.transitions(), d.transitions());
  // Stacks repeat the episode's first frame before its start.
  EXPECT_EQ(e.stack_frame(1, 0, 1, 0), e.frame(1, 0, 1));
  EXPECT_EQ(e.stack_frame(1, 2, 1, 0), e.frame(1, 0, 1));
  EXPECT_EQ(e.stack_frame(1, 2, 1, 2), e.frame(1, 2, 1));
  EXPECT_EQ(std::memcmp(e.frame(2, 1, 0), d.frame(2, 1, 0), d.frame_bytes()), 0);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST(Demos, RefusesBadFiles) {
  Rng rng(1, 2);
  const Demos d = random_demos(rng, {"h", "3"}, 3, 4, 24, 24, 4);
  const std::string good = (tmp_dir() / "good.demos").string();
  save_demos(good, d);
  const std::string bytes = read_file(good);
  auto variant = [&](const std::string& name, const std::string& content) {
    const std::string p = (tmp_dir() / name).string();
    std::ofstream(p, std::ios::binary) << content;
    return p;
  };
  expect_error((tmp_dir() / "missing.demos").string(), "no such demonstrations file");
  expect_error(variant("magic.demos", "NOTDEMOS" + bytes.substr(8)), "bad magic");
  std::string v = bytes;
  v[8] = 7;  // the version's low byte
  expect_error(variant("version.demos", v), "version 7");
  expect_error(variant("short.demos", bytes.substr(0, bytes.size() - 100)), "truncated");
  expect_error(variant("header.demos", bytes.substr(0, 12)), "truncated");
  std::string c = bytes;
  c[bytes.size() / 2] ^= 0x40;
  expect_error(variant("corrupt.demos", c), "checksum mismatch");
  expect_error(variant("long.demos", bytes + "xx"), "bytes after the checksum");
}

TEST(Demos, CheckNamesEachMismatch) {
  Rng rng(1, 2);
  const Demos d = random_demos(rng, {"h", "3"}, 3, 4, 24, 24, 4);
  auto refused = [&](const std::string& task, const std::vector<std::string>& cams, int size, int stack, int a,
                     int repeat, const std::string& needle) {
    try {
      check_demos(d, "f.demos", task, cams, size, size, stack, a, repeat);
      ADD_FAILURE() << "accepted; expected '" << needle << "'";
    } catch (const ArgError& e) {
      EXPECT_EQ(e.key(), "demos");
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  EXPECT_NO_THROW(check_demos(d, "f.demos", "cube-grasp", {"3"}, 24, 24, 3, 4, 1));
  refused("button-press", {"h"}, 24, 3, 4, 1, "holds cube-grasp demonstrations");
  refused("cube-grasp", {"3p"}, 24, 3, 4, 1, "no camera '3p'");
  refused("cube-grasp", {"h"}, 84, 3, 4, 1, "24x24 images");
  refused("cube-grasp", {"h"}, 24, 2, 4, 1, "frame stack 3");
  refused("cube-grasp", {"h"}, 24, 3, 5, 1, "4-d actions");
  refused("cube-grasp", {"h"}, 24, 3, 4, 2, "action repeat 1");
}

// ---- the discriminator --------------------------------------------------------------------------

// The penalty alone and the whole objective (BCE + penalty), in every weight and bias of a small
// MLP, against central differences; and the input gradient the penalty is built on against
// differences in x.
TEST(DacDiscriminator, PenaltyAndLossGradientsMatchDifferences) {
  const int in = 7, H = 9, n = 6;
  ParamStore ps;
  Mlp mlp(ps, in, H, 1);
  ps.finalize();
  mlp.init(ps, 4, 1);
  Mlp::Acts acts(mlp, 2 * n), gp_acts(mlp, n);
  Rng rng(3, 4);
  std::vector<float> xe(n * in), xp(n * in), xm(n * in);
  for (auto* v : {&xe, &xp}) {
    for (float& x : *v) x = 2.f * rng.uniform() - 1.f;
  }
  for (size_t i = 0; i < xm.size(); ++i) {
    const float u = (i / in) % 2 ? 0.3f : 0.8f;
    xm[i] = u * xe[i] + (1 - u) * xp[i];
  }
  // The input gradient g = grad_x h the penalty is built on: at one row with lambda = 1 the
  // penalty is (|g| - 1)^2, and |g| matches the norm of central differences of h in x at every
  // row where no component sits at a ReLU kink (one-sided differences that disagree).
  {
    double gn = 0;
    ps.zero_grad();
    const double p = gradient_penalty(mlp, ps, gp_acts, xm.data(), 1, 1.f, &gn);
    EXPECT_NEAR(p, (gn - 1) * (gn - 1), 1e-6);
    // Rows without a kink at all: the norm matches the differences' norm.
    int clean_rows = 0;
    for (int r = 0; r < n; ++r) {
      std::vector<float> xr(xm.begin() + r * in, xm.begin() + (r + 1) * in);
      auto hr = [&] { return double(mlp.forward(ps, acts, xr.data(), 1)[0]); };
      const double b0 = hr();
      double sr = 0;
      bool kink = false;
      for (int c = 0; c < in; ++c) {
        const float x0 = xr[c];
        xr[c] = x0 + 1e-3f;
        const double up = hr();
        xr[c] = x0 - 1e-3f;
        const double down = hr();
        xr[c] = x0;
        kink = kink || std::fabs((up - b0) - (b0 - down)) > 1e-5;
        sr += ((up - down) / 2e-3) * ((up - down) / 2e-3);
      }
      if (kink) continue;
      double gr = 0;
      gradient_penalty(mlp, ps, gp_acts, xr.data(), 1, 1.f, &gr);
      EXPECT_NEAR(gr, std::sqrt(sr), 2e-3 * std::sqrt(sr) + 1e-5) << "row " << r;
      ++clean_rows;
    }
    EXPECT_GE(clean_rows, n / 2);
  }
  std::vector<float> scratch;
  for (int which = 0; which < 2; ++which) {
    auto objective = [&] {
      ps.zero_grad();
      if (which == 0) return gradient_penalty(mlp, ps, gp_acts, xm.data(), n, 10.f);
      return discriminator_loss_backward(mlp, ps, acts, gp_acts, xe.data(), xp.data(), xm.data(), n, 10.f, scratch).loss;
    };
    objective();
    const std::vector<float> g(ps.grads(), ps.grads() + ps.size());
    // Every bias gets no penalty gradient (the ReLU masks are constant in the weights a.e.).
    if (which == 0) {
      for (int l = 0; l < 3; ++l) {
        for (int j = 0; j < mlp.layer(l).out; ++j) EXPECT_EQ(g[mlp.layer(l).b + j], 0.f);
      }
    }
    const int compared = compare_with_differences(ps, g, 200, objective, which ? "loss" : "penalty");
    EXPECT_GT(compared, 60) << (which ? "loss" : "penalty");
  }
}

// One discriminator step (BCE + penalty, its parameter gradients, one Adam step) against the
// independent PyTorch implementation tools/golden/dac_update.py, whose penalty gradient is
// autograd's double backward (create_graph=True): committed case tests/data/golden/dac-disc
// (in 69 = 64 features + flag + 4 actions, hidden 128, 64 rows of each kind; no PyTorch needed).
TEST(DacGolden, DiscriminatorStep) {
  const std::string dir = std::string(HANDS_SOURCE_DIR) + "/tests/data/golden/dac-disc/";
  auto load = [&](const std::string& name) { return read_npy(dir + name + ".npy").f32(name); };
  const std::vector<float> xe = load("x_e"), xp = load("x_p"), u = load("u");
  const int n = static_cast<int>(u.size()), in = static_cast<int>(xe.size()) / n;
  const int H = static_cast<int>(load("b1").size());
  ParamStore ps;
  Mlp mlp(ps, in, H, 1);
  ps.finalize();
  const char* names[6] = {"W1", "b1", "W2", "b2", "W3", "b3"};
  auto offset = [&](int k) { return k % 2 == 0 ? mlp.layer(k / 2).w : mlp.layer(k / 2).b; };
  for (int k = 0; k < 6; ++k) {
    const std::vector<float> v = load(names[k]);
    std::copy(v.begin(), v.end(), ps.param(offset(k)));
  }
  std::vector<float> xm(xe.size());
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < in; ++c) {
      const size_t j = static_cast<size_t>(i) * in + c;
      xm[j] = u[i] * xe[j] + (1 - u[i]) * xp[j];
    }
  }
  Mlp::Acts acts(mlp, 2 * n), gp_acts(mlp, n);
  std::vector<float> scratch;
  ps.zero_grad();
  const DiscLoss d = discriminator_loss_backward(mlp, ps, acts, gp_acts, xe.data(), xp.data(), xm.data(), n, 10.f, scratch);
  const std::vector<float> losses = load("losses");
  EXPECT_NEAR(d.loss, losses[0], 1e-5 * std::fabs(losses[0]));
  EXPECT_NEAR(d.bce, losses[1], 1e-5 * std::fabs(losses[1]));
  EXPECT_NEAR(d.penalty, losses[2], 1e-5 * std::fabs(losses[2]) + 1e-7);
  EXPECT_NEAR(d.grad_norm, losses[3], 1e-5 * std::fabs(losses[3]));
  for (int k = 0; k < 6; ++k) {
    const std::vector<float> g = load(std::string("grad.") + names[k]);
    float top = 0, worst = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      top = std::max(top, std::fabs(g[i]));
      worst = std::max(worst, std::fabs(g[i] - ps.grad(offset(k))[i]));
    }
    EXPECT_LE(worst, 2e-5f * top + 1e-9f) << "grad " << names[k] << " (largest " << top << ")";
    std::printf("grad %s: largest %.3g, worst error %.3g (%.2g of the largest)\n", names[k], double(top),
                double(worst), double(worst / std::max(top, 1e-30f)));
  }
  ps.adam_step({1e-3, 0.9, 0.999, 1e-8});
  for (int k = 0; k < 6; ++k) {
    const std::vector<float> after = load(std::string("after.") + names[k]);
    float worst = 0;
    for (size_t i = 0; i < after.size(); ++i) worst = std::max(worst, std::fabs(after[i] - ps.param(offset(k))[i]));
    EXPECT_LE(worst, 2e-7f) << "after " << names[k];
    std::printf("after %s: worst error %.3g\n", names[k], double(worst));
  }
}

// One whole DAC update against the independent PyTorch implementation
// tools/golden/dac_full_update.py (its docstring has the math and how to regenerate the case):
// committed case tests/data/golden/dac-h+3, written by `hands export learner=dac` (two cameras,
// 20 x 20 images, batch 8, feature_dim 6, hidden 16, discriminator 12 wide, 8 filters; targets
// and LayerNorm parameters perturbed; the batch's unshifted stacks with their shifts, its flags and
// its noise). The update runs twice: once whole (update_from_batch: losses and parameters after
// it), once stage by stage keeping the gradient each optimiser stepped with, which must leave
// bit-identical parameters (the stages are the update) and whose gradients are compared.
TEST(DacGolden, FullUpdate) {
  const std::string dir = std::string(HANDS_SOURCE_DIR) + "/tests/data/golden/dac-h+3";
  const std::string in = dir + "/input", ex = dir + "/expected";
  const DacConfig cfg = tools::read_dac_config(in);
  // Demonstrations only for the constructor's checks: the batch is imported.
  Rng demo_rng(1, 1);
  const Demos demos = random_demos(demo_rng, cfg.cameras, 1, 1, cfg.height, cfg.width, cfg.action_dim);
  DacAgent whole(cfg, demos), staged(cfg, demos);
  const int64_t update_index = tools::import_dac(whole, in);
  ASSERT_EQ(tools::import_dac(staged, in), update_index);
  const int B = cfg.batch, C = whole.num_cameras();

  // The committed batch reaches every branch: absorbing obs (no encoder gradient), terminal rows
  // (next obs absorbing), absorbing expert rows, clipped smoothing noise, the delayed steps.
  {
    const DacAgent::BatchInputs bi = whole.batch_inputs();
    int obs_abs = 0, terminal = 0, exp_abs = 0, clipped = 0;
    for (int i = 0; i < B; ++i) {
      obs_abs += bi.obs_abs[i] > 0;
      terminal += bi.next_abs[i] > 0 && bi.obs_abs[i] == 0;
      exp_abs += bi.exp_abs[i] > 0;
    }
    for (int i = 0; i < B * cfg.action_dim; ++i) clipped += std::fabs(cfg.target_noise * bi.eps_target[i]) > cfg.target_clip;
    EXPECT_GT(obs_abs, 0);
    EXPECT_GT(terminal, 0);
    EXPECT_GT(exp_abs, 0);
    EXPECT_LT(obs_abs + exp_abs, B);
    EXPECT_GT(clipped, 0);
  }
  const DacMetrics m = whole.update_from_batch(update_index);
  ASSERT_TRUE(m.actor_step);
  ASSERT_TRUE(m.target_step);

  auto stores = staged.stores();
  std::vector<std::vector<float>> grads(stores.size());
  auto keep = [&](size_t s) { grads[s].assign(stores[s]->grads(), stores[s]->grads() + stores[s]->size()); };
  const size_t Cs = static_cast<size_t>(C);
  DacMetrics sm;
  staged.encode();
  staged.disc_loss_backward(sm);
  keep(Cs + 2);
  staged.disc_step();
  staged.critic_target(sm);
  staged.critic_loss_backward(sm);
  for (size_t c = 0; c < Cs; ++c) keep(c);
  keep(Cs + 1);
  staged.critic_step();
  staged.actor_loss_backward(sm);
  keep(Cs);
  staged.actor_step();
  staged.soft_update();
  const auto whole_stores = whole.stores();
  for (size_t s = 0; s < stores.size(); ++s) {
    EXPECT_TRUE(std::equal(stores[s]->params(), stores[s]->params() + stores[s]->size(), whole_stores[s]->params()))
        << "the stages differ from update_from_batch in " << staged.store_names()[s];
  }

  // Tolerances, as the DrQ-v2 and DrQ golden tests (test_golden.cpp says why). Both sides
  // compute in float32 and sum in different orders, so values agree to a few float32 ulps of the
  // largest terms summed:
  // - losses and batch means: relative 1e-5 + 1e-6 absolute (sums of at most a few hundred
  //   products; the reward and everything after it also see the discriminator's Adam step);
  // - gradients: 1e-5 of the tensor's largest |gradient| + 1e-9 (accumulation over the batch and
  //   pixels; the penalty's parameter gradient is a closed-form double backward here and
  //   autograd's there: a different order again), scaled by 5 for convs 2-4 under Winograd
  //   F(4x4) (the fp32 default; test_golden.cpp measures its amplification) - applied to every
  //   tensor of the update, since the encoder's rounding reaches every feature;
  // - parameters after one Adam step from zero moments: the step is about +-lr whatever |g|, so
  //   what remains is float32 rounding of the parameter and of the soft update: 2.5e-7 absolute;
  //   an element whose gradient is within the gradient tolerance of 0 may step either way and is
  //   allowed 2 lr (counted and printed). The target stores have no gradient: 2.5e-7, plus tau
  //   times 2 lr where their online element was at the floor. With direct convolutions no element
  //   steps apart; with Winograd F(4x4) 66 do: weights of conv3 / conv4 whose exact gradient is 0
  //   (at these 5 x 5 and 3 x 3 maps every product reads a ReLU-dead input or output) get
  //   rounding-level gradients from the transforms, so Adam moves them part of a step.
  // Measured (AVX-512 kernels): direct - losses <= 2.4e-7 relative, gradients <= 7.4e-7 of the
  // tensor's max, parameters <= 1.5e-8; Winograd - losses <= 2.2e-6, gradients <= 3.7e-6 (the
  // conv1 bias of camera h, after three Winograd input gradients), parameters <= 1.5e-8.
  const double lr = cfg.lr, tau = cfg.tau;
  const double winograd = kernels::conv_algo() == kernels::ConvAlgo::winograd4 ? 5.0 : 1.0;
  const std::vector<float> want = read_npy(ex + "/losses.npy").f32("losses");
  ASSERT_EQ(want.size(), 10u);
  const double got[10] = {m.disc_loss, m.penalty, m.grad_norm, m.expert_d, m.policy_d, m.reward_mean,
                          m.critic_loss, m.q_mean, m.target_mean, m.actor_loss};
  const char* loss_names[10] = {"disc_loss", "penalty", "grad_norm", "expert_d", "policy_d", "reward_mean",
                                "critic_loss", "q_mean", "target_mean", "actor_loss"};
  double worst_loss = 0;
  std::string worst_loss_name;
  for (int i = 0; i < 10; ++i) {
    EXPECT_NEAR(got[i], want[i], 1e-5 * std::fabs(want[i]) + 1e-6) << loss_names[i];
    const double e = std::fabs(got[i] - want[i]) / (std::fabs(want[i]) + 1e-6);
    if (e > worst_loss) {
      worst_loss = e;
      worst_loss_name = loss_names[i];
    }
  }

  double worst_grad = 0, worst_param = 0;
  std::string worst_grad_name, worst_param_name;
  int floor_steps = 0;
  // Per online tensor (PyTorch's name and layout, which its target twin shares): whether each
  // element's gradient is at the rounding floor.
  std::map<std::string, std::vector<bool>> at_floor;
  const std::vector<tools::TensorRef> tensors = tools::dac_tensors(staged);
  for (const auto& t : tensors) {
    const size_t s = static_cast<size_t>(t.store);
    const std::string gfile = ex + "/grad." + t.name + ".npy";
    if (!fs::exists(gfile)) {
      ASSERT_NE(t.name.find("_target"), std::string::npos) << "no gradient file for " << t.name;
      continue;
    }
    const std::vector<float> g_want = read_npy(gfile).f32(t.name);
    // The kept gradients in PyTorch's layout: the store's grads temporarily the kept copy.
    ParamStore& ps = *stores[s];
    ASSERT_FALSE(grads[s].empty()) << t.name;
    std::vector<float> saved(ps.grads(), ps.grads() + ps.size());
    std::copy(grads[s].begin(), grads[s].end(), ps.grads());
    const std::vector<float> g = tools::to_torch(ps, t, true);
    std::copy(saved.begin(), saved.end(), ps.grads());
    ASSERT_EQ(g.size(), g_want.size()) << t.name;
    double g_max = 0;
    for (float v : g_want) g_max = std::max(g_max, double(std::fabs(v)));
    const double g_tol = winograd * 1e-5 * g_max + 1e-9;
    std::vector<bool>& floor = at_floor[t.name];
    for (size_t i = 0; i < g.size(); ++i) {
      const double e = std::fabs(double(g[i]) - g_want[i]);
      ASSERT_LE(e, g_tol) << "grad " << t.name << "[" << i << "] " << g[i] << " vs " << g_want[i];
      if (e / (g_max + 1e-30) > worst_grad) {
        worst_grad = e / (g_max + 1e-30);
        worst_grad_name = t.name;
      }
      floor.push_back(std::fabs(g_want[i]) <= g_tol);
    }
  }
  for (const auto& t : tensors) {
    // A target tensor's online twin: encoder_<cam>_target.X <- encoder_<cam>.X, critic_target.X <-
    // critic.X, actor_target.X <- actor.X.
    const size_t cut = t.name.find("_target");
    const bool target = cut != std::string::npos;
    const std::string online = target ? t.name.substr(0, cut) + t.name.substr(cut + 7) : t.name;
    ASSERT_TRUE(at_floor.count(online)) << t.name;
    const std::vector<bool>& floor = at_floor[online];
    const std::vector<float> p = tools::to_torch(*whole_stores[static_cast<size_t>(t.store)], t);
    const std::vector<float> p_want = read_npy(ex + "/" + t.name + ".npy").f32(t.name);
    ASSERT_EQ(p.size(), p_want.size()) << t.name;
    ASSERT_EQ(p.size(), floor.size()) << t.name;
    for (size_t i = 0; i < p.size(); ++i) {
      const double e = std::fabs(double(p[i]) - p_want[i]);
      if (floor[i]) {
        floor_steps += e > 2.5e-7;
        ASSERT_LE(e, (target ? tau : 1.0) * 2 * lr + 2.5e-7) << t.name << "[" << i << "]";
      } else {
        ASSERT_LE(e, 2.5e-7) << t.name << "[" << i << "] " << p[i] << " vs " << p_want[i];
        if (e > worst_param) {
          worst_param = e;
          worst_param_name = t.name;
        }
      }
    }
  }
  std::printf("dac-h+3 (%s convs): max loss rel err %.2e (%s), max grad err %.2e of the tensor's max (%s), "
              "max param abs err %.2e (%s), %d elements at the gradient floor stepped apart\n",
              kernels::conv_algo_name(kernels::conv_algo()), worst_loss, worst_loss_name.c_str(), worst_grad,
              worst_grad_name.c_str(), worst_param, worst_param_name.c_str(), floor_steps);
}

// The interchange (tools/interchange.hpp export_dac / import_dac): an agent of another seed that
// imports an export made right after gather performs the bit-identical update; the exported
// stacks cut with the exported shifts are the augmented batch; a missing tensor, a wrong shape
// and an out-of-range shift are refused, naming the file.
TEST(DacInterchange, RoundTripGivesTheSameUpdate) {
  const DacConfig cfg = tiny("h+3");
  const Demos demos = tiny_demos(cfg);
  DacAgent a(cfg, demos);
  DacConfig other = cfg;
  other.seed = 4;
  DacAgent b(other, demos);
  auto replay = dac_replay(cfg, "interchange.bin");
  Rng rng(3, 9);
  a.gather(*replay, rng, 4);
  const std::string dir = (tmp_dir() / "interchange").string();
  tools::export_dac(a, dir, 4);
  const DacConfig read = tools::read_dac_config(dir);
  EXPECT_EQ(read.cameras, cfg.cameras);
  EXPECT_EQ(read.disc_hidden, cfg.disc_hidden);
  EXPECT_EQ(read.target_noise, cfg.target_noise);
  EXPECT_EQ(read.seed, cfg.seed);
  EXPECT_EQ(tools::import_dac(b, dir), 4);
  const size_t img = size_t(cfg.batch) * cfg.height * cfg.width * 3 * cfg.frame_stack;
  for (int c = 0; c < 2; ++c) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(std::equal(a.batch_inputs().images[c][k], a.batch_inputs().images[c][k] + img,
                             b.batch_inputs().images[c][k]))
          << "camera " << c << " kind " << k;
    }
  }
  a.update_from_batch(4);
  b.update_from_batch(4);
  const auto sa = a.stores(), sb = b.stores();
  for (size_t s = 0; s < sa.size(); ++s) {
    EXPECT_TRUE(std::equal(sa[s]->params(), sa[s]->params() + sa[s]->size(), sb[s]->params())) << a.store_names()[s];
  }
  auto error_of = [&](const std::string& needle) {
    try {
      tools::import_dac(b, dir);
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      return;
    }
    ADD_FAILURE() << "imported; expected an error naming " << needle;
  };
  const int32_t bad[2 * 7] = {0, 9};  // (B, 2) with a shift beyond 2 pad = 8
  write_npy(dir + "/batch.shifts_next_3.npy", bad, {7, 2});
  error_of("batch.shifts_next_3");
  write_npy(dir + "/batch.shifts_next_3.npy", bad, {2, 7});
  error_of("batch.shifts_next_3");
  fs::remove(dir + "/discriminator.2.weight.npy");
  error_of("discriminator.2.weight");
}

// ---- the agent ----------------------------------------------------------------------------------

TEST(Dac, ActorAndCriticGradientsMatchDifferences) {
  const DacConfig cfg = tiny("h");
  const Demos demos = tiny_demos(cfg);
  DacAgent agent(cfg, demos);
  auto replay = dac_replay(cfg, "fd.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  agent.update_from_batch(0);  // Q depends on the action afterwards
  agent.gather(*replay, rng, 1);
  agent.encode();
  DacMetrics m;
  agent.disc_loss_backward(m);
  agent.critic_target(m);
  auto stores = agent.stores();
  const auto names = agent.store_names();
  ASSERT_EQ(names[1], "actor");
  {
    auto objective = [&] {
      DacMetrics mm;
      return agent.actor_loss_backward(mm);
    };
    objective();
    const std::vector<float> g(stores[1]->grads(), stores[1]->grads() + stores[1]->size());
    EXPECT_GT(compare_with_differences(*stores[1], g, 24, objective, "actor"), 10);
  }
  {
    // The critic objective in the critic and the shared encoder: the encoder's parameters change
    // the features, so re-encode for each evaluation (the targets stay as computed).
    auto objective = [&] {
      DacMetrics mm;
      agent.encode();
      return agent.critic_loss_backward(mm);
    };
    objective();
    for (size_t s : {size_t{0}, size_t{2}}) {
      const std::vector<float> g(stores[s]->grads(), stores[s]->grads() + stores[s]->size());
      EXPECT_GT(compare_with_differences(*stores[s], g, 16, objective, names[s]), 5) << names[s];
    }
  }
  {
    // The discriminator objective in its store, at the agent's own (detached) batch.
    ASSERT_EQ(names[3], "discriminator");
    auto objective = [&] {
      DacMetrics mm;
      return agent.disc_loss_backward(mm);
    };
    objective();
    const std::vector<float> g(stores[3]->grads(), stores[3]->grads() + stores[3]->size());
    EXPECT_GT(compare_with_differences(*stores[3], g, 24, objective, "discriminator"), 10);
  }
}

// Terminal transitions: env 0's first episode ends with a terminal observation at step 16; env
// 1's and env 0's second are running. The sampled policy rows hold absorbing rows at about
// the DAC buffer's frequency (one per terminal transition: 1 / (28 + 1 + ...) here).
TEST(Dac, AbsorbingStatesInTheBatch) {
  DacConfig cfg = tiny("h");
  cfg.batch = 400;
  const Demos demos = tiny_demos(cfg);
  DacAgent agent(cfg, demos);
  auto replay = dac_replay(cfg, "absorbing.bin");
  EXPECT_TRUE(agent.terminal_transition(*replay, 0, 15));
  EXPECT_FALSE(agent.terminal_transition(*replay, 0, 14));
  EXPECT_FALSE(agent.terminal_transition(*replay, 1, 28));
  EXPECT_FALSE(agent.terminal_transition(*replay, 0, 20));
  Rng rng(2, 2);
  agent.gather(*replay, rng, 0);
  agent.encode();
  DacMetrics m;
  agent.disc_loss_backward(m);
  // Replay transitions: env 0 has 16 + 12, env 1 29 (57), plus 1 absorbing: 1/58 of the rows.
  EXPECT_GT(m.absorbing_policy, 0.0);
  EXPECT_LT(m.absorbing_policy, 0.06);
  // Demos: 5 episodes of lengths 1 + 7e % 6 (1..5, 15 transitions), 3 terminal: 3 / 18.
  const double n = double(demos.transitions()), k = double(demos.terminal_episodes());
  EXPECT_NEAR(m.absorbing_expert, k / (n + k), 0.06);
  cfg.absorbing = false;
  DacAgent plain(cfg, demos);
  plain.gather(*replay, rng, 0);
  plain.encode();
  DacMetrics p;
  plain.disc_loss_backward(p);
  EXPECT_EQ(p.absorbing_policy, 0.0);
  EXPECT_EQ(p.absorbing_expert, 0.0);
  EXPECT_EQ(plain.repr_dim(), agent.repr_dim() - 1);
}

TEST(Dac, UpdatesAreIdenticalForOneAndTwoThreads) {
  std::vector<float> params[2];
  std::vector<float> actions[2];
  for (int threads = 1; threads <= 2; ++threads) {
    ThreadLimit limit(threads);
    DacConfig cfg = tiny("h+3");
    cfg.batch = 9;
    const Demos demos = tiny_demos(cfg);
    DacAgent agent(cfg, demos);
    auto replay = dac_replay(cfg, "threads.bin");
    Rng rng(1, 1);
    for (int u = 0; u < 4; ++u) agent.update(*replay, rng, 100 + u, u);
    for (ParamStore* ps : agent.stores()) {
      params[threads - 1].insert(params[threads - 1].end(), ps->params(), ps->params() + ps->size());
      params[threads - 1].insert(params[threads - 1].end(), ps->adam_m(), ps->adam_m() + ps->size());
    }
    std::vector<const uint8_t*> frames;
    for (int e = 0; e < 2; ++e)
      for (int c = 0; c < 2; ++c)
        for (int f = 0; f < 3; ++f) frames.push_back(replay->stack_frame(e, 20, c, f));
    std::vector<float> a(8);
    agent.act(a.data(), frames.data(), nullptr, 2, 0, false, 77);
    actions[threads - 1] = a;
  }
  EXPECT_EQ(params[0], params[1]);
  EXPECT_EQ(actions[0], actions[1]);
}

// The actor never trains the encoder; the discriminator neither (it reads detached features);
// the critic does; targets move by tau every target_every updates.
TEST(Dac, WhoTrainsWhat) {
  const DacConfig cfg = tiny("h");
  const Demos demos = tiny_demos(cfg);
  DacAgent agent(cfg, demos);
  auto replay = dac_replay(cfg, "who.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  agent.encode();
  auto stores = agent.stores();
  DacMetrics m;
  for (ParamStore* ps : stores) ps->zero_grad();
  agent.disc_loss_backward(m);
  agent.actor_loss_backward(m);
  auto nonzero = [](ParamStore* ps) {
    for (size_t i = 0; i < ps->size(); ++i) {
      if (ps->grads()[i] != 0.f) return true;
    }
    return false;
  };
  EXPECT_FALSE(nonzero(stores[0]));  // encoder: neither the discriminator nor the actor
  EXPECT_TRUE(nonzero(stores[1]));   // actor
  EXPECT_TRUE(nonzero(stores[3]));   // discriminator
  agent.critic_target(m);
  agent.critic_loss_backward(m);
  EXPECT_TRUE(nonzero(stores[0]));
  std::vector<float> before(stores[4]->params(), stores[4]->params() + stores[4]->size());
  agent.update_from_batch(1);  // no target step at odd updates
  EXPECT_TRUE(std::equal(before.begin(), before.end(), stores[4]->params()));
  agent.update_from_batch(2);
  EXPECT_FALSE(std::equal(before.begin(), before.end(), stores[4]->params()));
}

}  // namespace hands::learn
