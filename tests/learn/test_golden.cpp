// The interchange with PyTorch (tools/interchange.hpp) and the golden test of one whole DrQ-v2
// update: the committed inputs under tests/data/golden/<case>/input (parameters, one augmented
// batch and its noise, written by `hands export`) go through our update_from_batch, and the losses,
// every parameter after the update and the gradients left in the stores are compared with what an
// independent PyTorch implementation (tools/golden/drqv2_update.py) wrote to <case>/expected.
// Only the committed files are read: no PyTorch is needed to run this test.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/npy.hpp"
#include "learn/agents/drqv2.hpp"
#include "tools/interchange.hpp"

namespace hands::tools {

namespace {

namespace fs = std::filesystem;
using learn::Agent;
using learn::AgentConfig;

std::string temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("hands_golden_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

AgentConfig tiny(const std::string& preset, uint64_t seed) {
  AgentConfig c;
  c.spec = learn::agent_preset(preset, learn::task_regularisers("button-press"));
  c.height = c.width = 24;
  c.feature_dim = 6;
  c.hidden = 16;
  c.filters = 8;
  c.batch = 5;
  c.max_act_batch = 2;
  c.seed = seed;
  return c;
}

std::unique_ptr<learn::Replay> random_replay(const AgentConfig& a, const std::string& path) {
  learn::ReplayConfig c;
  c.capacity = 200;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.spec.cameras.size());
  c.height = a.height;
  c.width = a.width;
  auto r = std::make_unique<learn::Replay>(c, path);
  Rng rng(5, 5);
  learn::fill_random(*r, rng, 20);
  return r;
}

std::vector<float> all_params(Agent& agent) {
  std::vector<float> out;
  for (const TensorRef& t : agent_tensors(agent)) {
    const auto v = to_torch(agent, t);
    out.insert(out.end(), v.begin(), v.end());
  }
  return out;
}

// A message naming `what` for the exception `f` throws, or "" if it throws none.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Npy, RoundTripAndValidation) {
  const std::string dir = temp_dir("npy");
  const std::vector<float> f = {1.5f, -2.0f, 3.25f, 0.0f, 1e-8f, -7.0f};
  write_npy(dir + "/f.npy", f.data(), {2, 3});
  const NpyArray a = read_npy(dir + "/f.npy");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(a.f32("f"), f);
  EXPECT_THROW(a.u8("f"), Error);
  const uint8_t u[4] = {0, 7, 255, 3};
  write_npy(dir + "/u.npy", u, {4});
  EXPECT_EQ(read_npy(dir + "/u.npy").u8("u"), (std::vector<uint8_t>{0, 7, 255, 3}));
  const float s = 0.99f;
  write_npy(dir + "/s.npy", &s, {});
  EXPECT_TRUE(read_npy(dir + "/s.npy").shape.empty());
  // The header is padded so the data starts on a 64-byte boundary, as NumPy writes it.
  EXPECT_EQ(read_file(dir + "/s.npy").size() % 64, sizeof(float));

  // Truncated data, bad magic, an unsupported dtype: refused, naming the file.
  std::string bytes = read_file(dir + "/f.npy");
  write_file_atomic(dir + "/short.npy", bytes.substr(0, bytes.size() - 1));
  EXPECT_NE(error_of([&] { read_npy(dir + "/short.npy"); }).find("short.npy"), std::string::npos);
  write_file_atomic(dir + "/magic.npy", "PK" + bytes.substr(2));
  EXPECT_NE(error_of([&] { read_npy(dir + "/magic.npy"); }).find("magic"), std::string::npos);
  std::string f8 = bytes;
  f8.replace(f8.find("<f4"), 3, "<f8");
  write_file_atomic(dir + "/f8.npy", f8);
  EXPECT_NE(error_of([&] { read_npy(dir + "/f8.npy"); }).find("<f8"), std::string::npos);
  EXPECT_NE(error_of([&] { read_npy(dir + "/missing.npy"); }).find("missing.npy"), std::string::npos);
}

TEST(Interchange, ParamsRoundTripAndRefusals) {
  const std::string dir = temp_dir("params");
  Agent a(tiny("h+3+p+vib3", 3));
  export_agent(a, dir);
  // Another seed: different parameters until imported.
  Agent b(tiny("h+3+p+vib3", 4));
  EXPECT_NE(all_params(a), all_params(b));
  import_agent(b, dir);
  EXPECT_EQ(all_params(a), all_params(b));
  for (size_t s = 0; s < a.stores().size(); ++s) {
    const learn::ParamStore& pa = *a.stores()[s];
    const learn::ParamStore& pb = *b.stores()[s];
    EXPECT_TRUE(std::equal(pa.params(), pa.params() + pa.size(), pb.params())) << a.store_names()[s];
  }
  const AgentConfig c = read_agent_config(dir);
  EXPECT_EQ(c.spec.name, "h+3+p+vib3");
  EXPECT_EQ(c.spec.cameras, a.config().spec.cameras);
  EXPECT_EQ(c.spec.vib_beta, a.config().spec.vib_beta);
  EXPECT_EQ(c.feature_dim, 6);
  EXPECT_EQ(c.height, 24);
  EXPECT_EQ(c.seed, 3u);

  // PyTorch's shapes and names.
  const NpyArray conv = read_npy(dir + "/encoder_h.convs.0.weight.npy");
  EXPECT_EQ(conv.shape, (std::vector<int64_t>{8, 9, 3, 3}));
  EXPECT_EQ(read_npy(dir + "/encoder_3.trunk.0.weight.npy").shape, (std::vector<int64_t>{12, 8 * 5 * 5}));
  EXPECT_EQ(read_npy(dir + "/critic.Q2.4.weight.npy").shape, (std::vector<int64_t>{1, 16}));

  // A wrong shape and a missing file are refused, naming the tensor.
  Agent other(tiny("h+3+p", 3));  // no VIB: encoder_3's trunk is 6 wide, not 12
  const std::string wrong = error_of([&] { import_agent(other, dir); });
  EXPECT_NE(wrong.find("encoder_3.trunk.0.weight"), std::string::npos) << wrong;
  fs::remove(dir + "/actor.policy.2.bias.npy");
  const std::string missing = error_of([&] { import_agent(b, dir); });
  EXPECT_NE(missing.find("actor.policy.2.bias"), std::string::npos) << missing;
}

TEST(Interchange, BatchRoundTripGivesTheSameUpdate) {
  const std::string dir = temp_dir("batch");
  const AgentConfig cfg = tiny("h+3+p+vib3", 3);
  Agent a(cfg), b(cfg);
  auto replay = random_replay(cfg, dir + "/replay.bin");
  Rng rng(1, 2);
  a.gather(*replay, rng, 11);
  export_agent(a, dir);
  export_batch(a, dir, 1234, 11);
  const BatchIndex bi = import_batch(b, dir);
  EXPECT_EQ(bi.step, 1234);
  EXPECT_EQ(bi.update_index, 11);
  const learn::UpdateMetrics ma = a.update_from_batch(1234, 11);
  const learn::UpdateMetrics mb = b.update_from_batch(bi.step, bi.update_index);
  EXPECT_EQ(ma.critic_loss, mb.critic_loss);
  EXPECT_EQ(ma.actor_loss, mb.actor_loss);
  EXPECT_EQ(all_params(a), all_params(b));
  // The noise files hold N(0, 1) draws of the documented shapes.
  const NpyArray eps = read_npy(dir + "/noise.vib_obs_3.npy");
  EXPECT_EQ(eps.shape, (std::vector<int64_t>{5, 6}));
  EXPECT_FALSE(fs::exists(dir + "/noise.vib_obs_h.npy"));  // camera h has no VIB
  EXPECT_EQ(read_npy(dir + "/batch.obs_h.npy").shape, (std::vector<int64_t>{5, 9, 24, 24}));
}

// ---- golden -----------------------------------------------------------------------------------

namespace {

const std::string kGolden = std::string(HANDS_SOURCE_DIR) + "/tests/data/golden/";

struct Worst {
  double err = 0;
  std::string where;
  void see(double e, const std::string& w) {
    if (e > err) {
      err = e;
      where = w;
    }
  }
};

// `dir` holds input/ (from `hands export`) and expected/ (from drqv2_update.py); `name` labels it.
void check_golden(const std::string& dir, const std::string& name) {
  const std::string in = dir + "/input", ex = dir + "/expected";
  Agent agent(read_agent_config(in));
  import_agent(agent, in);
  const BatchIndex bi = import_batch(agent, in);
  const learn::UpdateMetrics m = agent.update_from_batch(bi.step, bi.update_index);
  const double lr = agent.config().lr;

  // Tolerances. Both sides compute in float32 but sum in different orders (our tiled / chunked
  // kernels against PyTorch's), so values agree to a few float32 ulps of the largest terms summed:
  // - losses: relative 1e-5 (they are sums of at most a few hundred products);
  // - gradients: 1e-5 of the tensor's largest |gradient| (accumulation over batch and pixels
  //   amplifies the per-term rounding), plus 1e-9 absolute;
  // - parameters after one Adam step from zero moments: the step is lr * g / (|g| + eps), about
  //   +-lr whatever |g|, so gradient errors barely move it; what remains is float32 rounding of
  //   the parameter and of the target's soft update: 2.5e-7 absolute (two ulps at |p| = 1, a
  //   quarter of a percent of the step). An element whose gradient is at the rounding floor
  //   (|g| within the gradient tolerance of zero) may step either way and is allowed 2 lr; the
  //   test reports how many did (none in the committed cases).
  // Measured (reference, AVX2 and AVX-512 kernels): losses <= 3e-6 relative (the actor loss of
  // `p`, a mean of Q values that nearly cancel), gradients <= 3e-6
  // of the tensor's max, parameters <= 4e-9.
  // HANDS_CONV=winograd (F(4x4) for convs 2-4): its transforms amplify rounding. The tested
  // worst-case bound (test_winograd.cpp) is kappa^2 (C + 27) / (9 C + 1) = 176x the direct one
  // for C = 32; in practice its RMS error against fp64 on these layer shapes is at most 4.3x the
  // direct kernels' (Winograd.ErrorAgainstDirect asserts <= 5x), and here the largest gradient
  // error is 1.06e-5 of the tensor's max (conv2's bias gradient of h+3+p+vib3, after three
  // Winograd input gradients) against 1.1e-6 for direct. So the gradient tolerance is scaled by
  // 5 for winograd4 (4.7x headroom over the measured error, as 1e-5 has over direct's). Losses
  // and parameters pass with their tolerances unchanged; winograd2 (32-term sums instead of 288)
  // is more accurate than direct and keeps everything.
  const double winograd_factor = kernels::conv_algo() == kernels::ConvAlgo::winograd4 ? 5.0 : 1.0;
  const NpyArray losses_file = read_npy(ex + "/losses.npy");
  const std::vector<float> want = losses_file.f32("losses");
  ASSERT_EQ(want.size(), 7u);
  const double got[7] = {m.critic_loss, m.actor_loss, m.q_mean, m.target_mean, m.kl, m.kl_weighted, m.l2};
  const char* loss_names[7] = {"critic_loss", "actor_loss", "q_mean", "target_mean", "kl", "kl_weighted", "l2"};
  Worst loss_err;
  for (int i = 0; i < 7; ++i) {
    const double tol = 1e-5 * std::fabs(want[i]) + 1e-6;
    EXPECT_NEAR(got[i], want[i], tol) << name << " " << loss_names[i];
    loss_err.see(std::fabs(got[i] - want[i]) / (std::fabs(want[i]) + 1e-6), loss_names[i]);
  }

  Worst param_err, grad_err;
  int floor_steps = 0;
  for (const TensorRef& t : agent_tensors(agent)) {
    const std::vector<float> p = to_torch(agent, t);
    const std::vector<float> p_want = read_npy(ex + "/" + t.name + ".npy").f32(t.name);
    ASSERT_EQ(p.size(), p_want.size()) << t.name;
    std::vector<float> g_want(p.size(), 1.0f);
    double g_tol = 0;
    const bool has_grad = t.name.rfind("critic_target.", 0) != 0;
    if (has_grad) {
      const std::vector<float> g = to_torch(agent, t, true);
      g_want = read_npy(ex + "/grad." + t.name + ".npy").f32(t.name);
      double g_max = 0;
      for (float v : g_want) g_max = std::max(g_max, double(std::fabs(v)));
      g_tol = 1e-5 * winograd_factor * g_max + 1e-9;
      for (size_t i = 0; i < g.size(); ++i) {
        const double e = std::fabs(double(g[i]) - g_want[i]);
        ASSERT_LE(e, g_tol) << name << " grad " << t.name << "[" << i << "] " << g[i] << " vs " << g_want[i];
        grad_err.see(e / (g_max + 1e-30), t.name);
      }
    }
    for (size_t i = 0; i < p.size(); ++i) {
      const bool at_floor = has_grad && std::fabs(g_want[i]) <= g_tol;
      const double e = std::fabs(double(p[i]) - p_want[i]);
      if (at_floor) {
        floor_steps += e > 2.5e-7;
        ASSERT_LE(e, 2 * lr + 1e-6) << name << " " << t.name << "[" << i << "]";
      } else {
        ASSERT_LE(e, 2.5e-7) << name << " " << t.name << "[" << i << "] " << p[i] << " vs " << p_want[i];
        param_err.see(e, t.name);
      }
    }
  }
  std::printf("%s: max loss rel err %.2e (%s), max param abs err %.2e (%s), max grad err %.2e of the "
              "tensor's max (%s), %d elements at the gradient floor stepped apart\n",
              name.c_str(), loss_err.err, loss_err.where.c_str(), param_err.err, param_err.where.c_str(),
              grad_err.err, grad_err.where.c_str(), floor_steps);
}

// ---- bf16 ---------------------------------------------------------------------------------------
//
// The same committed cases with precision = bf16 (every convolution and Linear product on bf16
// operands, fp32 accumulation; LayerNorm, Tanh, losses, VIB and Adam fp32) against the fp32
// PyTorch update. Each product is within 2^-7 sum |x||w| of fp32 (test_bf16.cpp), but how far
// that moves a loss or a gradient depends on the network's conditioning at these weights: at
// the tiny golden sizes (batch 5, 24 x 24 images, ReLUs near their kinks) rounding the parameters
// alone to bf16 precision moves gradients by tens of percent of their norm. So the tolerances are
// calibrated, per case, by that sensitivity: S = the largest deviation from PyTorch, over three
// draws, of our fp32 update on parameters multiplied by (1 + u), u uniform in +-2^-8 (the
// relative change rounding a parameter to bf16 can make). bf16 rounds the parameters *and* every
// activation and gradient operand (three sources of errors of that size), so it may deviate more,
// by a factor we bound by 4 (measured: at most 2.8, where S is smallest):
// - losses: |bf16 - torch| <= 4 S_loss + 2^-7 |torch| + 1e-6 (measured <= 9e-3 relative);
// - gradients, per tensor, relative L2: ||g_bf16 - g_torch|| / ||g_torch|| <= 4 S_tensor + 0.02
//   (measured <= 0.27; a wrong kernel is off by O(1));
// - parameters after the step: Adam's first step from zero moments is -lr g / (|g| + eps), so an
//   encoder or actor parameter must differ from PyTorch's by exactly what the two gradients'
//   step directions differ, lr |s(g_bf16) - s(g_torch)| with s(g) = g / (|g| + eps), within fp32
//   rounding (2.5e-7); a critic parameter (whose stored gradient is not the one it stepped with)
//   by 0 or one flipped step 2 lr, for at most a tenth of them; the target critic by tau times
//   the critic's difference.

// Every parameter of `agent` times (1 + u), u uniform in +-2^-8 from (seed, stream).
void perturb(Agent& agent, uint64_t stream) {
  Rng rng(77, stream);
  for (learn::ParamStore* ps : agent.stores()) {
    for (size_t i = 0; i < ps->size(); ++i) {
      ps->params()[i] *= 1.0f + (2.0f * static_cast<float>(rng.uniform()) - 1.0f) * 0x1p-8f;
    }
  }
}

struct Update {
  double losses[7];
  std::vector<std::vector<float>> grads, params;  // per tensor of agent_tensors
};

Update run_update(const std::string& in, kernels::Precision precision, int perturbation) {
  AgentConfig config = read_agent_config(in);
  config.precision = precision;
  Agent agent(config);
  import_agent(agent, in);
  if (perturbation > 0) perturb(agent, static_cast<uint64_t>(perturbation));
  const BatchIndex bi = import_batch(agent, in);
  const learn::UpdateMetrics m = agent.update_from_batch(bi.step, bi.update_index);
  Update u{{m.critic_loss, m.actor_loss, m.q_mean, m.target_mean, m.kl, m.kl_weighted, m.l2}, {}, {}};
  for (const TensorRef& t : agent_tensors(agent)) {
    const bool has_grad = t.name.rfind("critic_target.", 0) != 0;
    u.grads.push_back(has_grad ? to_torch(agent, t, true) : std::vector<float>());
    u.params.push_back(to_torch(agent, t));
  }
  return u;
}

double rel_l2(const std::vector<float>& a, const std::vector<float>& b) {
  double e = 0, n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    e += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    n += double(b[i]) * b[i];
  }
  return n > 0 ? std::sqrt(e / n) : std::sqrt(e);
}

void check_golden_bf16(const std::string& c) {
  if (!kernels::bf16_supported(kernels::table())) {
    GTEST_SKIP() << "the process kernel table '" << kernels::table().name << "' has no bf16 kernels";
  }
  const std::string in = kGolden + c + "/input", ex = kGolden + c + "/expected";
  const AgentConfig config = read_agent_config(in);
  const double lr = config.lr, tau = config.tau;
  const Update bf = run_update(in, kernels::Precision::bf16, 0);
  std::vector<Update> pert;
  for (int s = 1; s <= 3; ++s) pert.push_back(run_update(in, kernels::Precision::fp32, s));

  const std::vector<float> want = read_npy(ex + "/losses.npy").f32("losses");
  ASSERT_EQ(want.size(), 7u);
  const char* loss_names[7] = {"critic_loss", "actor_loss", "q_mean", "target_mean", "kl", "kl_weighted", "l2"};
  Worst loss_err;
  for (int i = 0; i < 7; ++i) {
    double sens = 0;
    for (const Update& p : pert) sens = std::max(sens, std::fabs(p.losses[i] - want[i]));
    const double e = std::fabs(bf.losses[i] - want[i]);
    EXPECT_LE(e, 4 * sens + 0x1p-7 * std::fabs(want[i]) + 1e-6) << c << " " << loss_names[i];
    loss_err.see(e / (std::fabs(want[i]) + 1e-6), loss_names[i]);
  }

  Worst grad_err, step_err;
  double worst_ratio = 0;
  int flips = 0, critic_flips = 0, critic_params = 0;
  const std::vector<TensorRef> tensors = [&] {
    Agent a(config);
    return agent_tensors(a);
  }();
  // The critic's step differences, for its target's.
  std::map<std::string, std::vector<double>> critic_step;
  auto s = [](double g) { return g / (std::fabs(g) + 1e-8); };
  for (size_t k = 0; k < tensors.size(); ++k) {
    const std::string& name = tensors[k].name;
    if (bf.grads[k].empty()) continue;
    const std::vector<float> g_want = read_npy(ex + "/grad." + name + ".npy").f32(name);
    const std::vector<float> p_want = read_npy(ex + "/" + name + ".npy").f32(name);
    ASSERT_EQ(g_want.size(), bf.grads[k].size()) << name;
    double sens = 0;
    for (const Update& p : pert) sens = std::max(sens, rel_l2(p.grads[k], g_want));
    const double e = rel_l2(bf.grads[k], g_want);
    EXPECT_LE(e, 4 * sens + 0.02) << c << " grad " << name << " (fp32 sensitivity " << sens << ")";
    grad_err.see(e, name);
    if (sens > 0) worst_ratio = std::max(worst_ratio, e / sens);
    // The critic's gradients left in the store are the actor objective's (its own were used
    // and zeroed), so its step is not explained by them: a critic parameter may differ by a
    // whole flipped step (2 lr) and the test counts how many do.
    const bool critic = name.rfind("critic.", 0) == 0;
    std::vector<double>& steps = critic_step[name];
    for (size_t i = 0; i < g_want.size(); ++i) {
      const double pe = std::fabs(double(bf.params[k][i]) - p_want[i]);
      if (critic) {
        ASSERT_LE(pe, 2 * lr + 2.5e-7) << c << " " << name << "[" << i << "]";
        critic_flips += pe > 2.5e-7;
        ++critic_params;
        steps.push_back(pe);
        continue;
      }
      const double d = lr * std::fabs(s(bf.grads[k][i]) - s(g_want[i]));
      flips += (bf.grads[k][i] > 0) != (g_want[i] > 0);
      ASSERT_LE(std::fabs(pe - d), 2.5e-7) << c << " " << name << "[" << i << "]";
      step_err.see(std::fabs(pe - d), name);
    }
  }
  // critic_target.X = (1 - tau) old + tau critic.X after the step.
  for (size_t k = 0; k < tensors.size(); ++k) {
    const std::string& name = tensors[k].name;
    if (!bf.grads[k].empty()) continue;
    const std::string online = "critic." + name.substr(std::string("critic_target.").size());
    ASSERT_TRUE(critic_step.count(online)) << name;
    const std::vector<double>& steps = critic_step[online];
    const std::vector<float> p_want = read_npy(ex + "/" + name + ".npy").f32(name);
    for (size_t i = 0; i < p_want.size(); ++i) {
      const double pe = std::fabs(double(bf.params[k][i]) - p_want[i]);
      ASSERT_LE(pe, tau * steps[i] + 2.5e-7) << c << " " << name << "[" << i << "]";
    }
  }
  // A flipped critic step needs a critic gradient within its error of zero: a small fraction.
  EXPECT_LE(critic_flips, critic_params / 10) << c;
  std::printf("%s bf16: max loss rel err %.2e (%s), max grad rel L2 err %.3f (%s; at most %.2f x the "
              "fp32 2^-8-perturbation deviation), %d gradient signs flipped, encoder/actor steps "
              "explained by the gradients to %.1e, %d of %d critic steps flipped\n",
              c.c_str(), loss_err.err, loss_err.where.c_str(), grad_err.err, grad_err.where.c_str(),
              worst_ratio, flips, step_err.err, critic_flips, critic_params);
}

}  // namespace

TEST(GoldenBf16, Plain) { check_golden_bf16("h+3+p"); }
TEST(GoldenBf16, Vib3) { check_golden_bf16("h+3+p+vib3"); }
TEST(GoldenBf16, BothVibs) { check_golden_bf16("h+3+p+vibh+vib3"); }
TEST(GoldenBf16, L2) { check_golden_bf16("h+3+p+l2"); }
TEST(GoldenBf16, ProprioOnly) { check_golden_bf16("p"); }

// bf16 updates (every layer in bf16, the target critic too) are bit-identical for 1 and 2
// threads, like fp32 ones.
TEST(GoldenBf16, UpdateIdenticalForOneAndTwoThreads) {
  if (!kernels::bf16_supported(kernels::table())) {
    GTEST_SKIP() << "the process kernel table '" << kernels::table().name << "' has no bf16 kernels";
  }
  const std::string in = kGolden + "h+3+p+vib3/input";
  Update u[2];
  for (int t = 0; t < 2; ++t) {
    ThreadLimit limit(t + 1);
    u[t] = run_update(in, kernels::Precision::bf16, 0);
  }
  for (int i = 0; i < 7; ++i) EXPECT_EQ(u[0].losses[i], u[1].losses[i]) << i;
  EXPECT_EQ(u[0].grads, u[1].grads);
  EXPECT_EQ(u[0].params, u[1].params);
}

TEST(Golden, Plain) { check_golden(kGolden + "h+3+p", "h+3+p"); }
TEST(Golden, Vib3) { check_golden(kGolden + "h+3+p+vib3", "h+3+p+vib3"); }
TEST(Golden, BothVibs) { check_golden(kGolden + "h+3+p+vibh+vib3", "h+3+p+vibh+vib3"); }
TEST(Golden, L2) { check_golden(kGolden + "h+3+p+l2", "h+3+p+l2"); }
TEST(Golden, ProprioOnly) { check_golden(kGolden + "p", "p"); }

// Any other case, e.g. a trainer run's agent and batch (`hands export run=RUN out=D/input`, then
// drqv2_update.py D/input D/expected): HANDS_GOLDEN_CASE=D.
TEST(Golden, FromEnvironment) {
  const char* dir = std::getenv("HANDS_GOLDEN_CASE");
  if (!dir) GTEST_SKIP() << "HANDS_GOLDEN_CASE not set";
  check_golden(dir, dir);
}

}  // namespace hands::tools
