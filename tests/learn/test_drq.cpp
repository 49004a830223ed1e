// The DrQ (SAC) agent: finite-difference checks of the tanh-squashed Gaussian (log-probability
// and its gradient), the temperature loss, the actor loss through the squashing and the critic
// objective; the golden test of one whole update against tools/golden/drq_update.py (committed
// data under tests/data/golden/drq-<preset>; no PyTorch is needed to run it); determinism for 1
// and 2 threads; the augmentation, aug=none and timeout_terminal as they reach the batch.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/npy.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "learn/agents/drq.hpp"
#include "learn/nn/squashed_gaussian.hpp"
#include "learn/replay/replay.hpp"
#include "tools/interchange.hpp"

namespace hands::learn {

namespace {

namespace fs = std::filesystem;

DrqConfig tiny(const std::string& preset) {
  DrqConfig c = drq_preset(preset);
  c.height = c.width = 24;
  c.feature_dim = 6;
  c.hidden = 16;
  c.filters = 8;
  c.batch = 5;
  c.proprio_dim = 4;
  c.max_act_batch = 4;
  c.seed = 3;
  return c;
}

std::unique_ptr<Replay> random_replay(const DrqConfig& a, const std::string& name) {
  ReplayConfig c;
  c.capacity = 200;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.cameras.size());
  c.height = a.height;
  c.width = a.width;
  c.proprio_dim = a.proprio_dim;
  c.action_dim = a.action_dim;
  auto r = std::make_unique<Replay>(c, (fs::temp_directory_path() / name).string());
  Rng rng(5, 5);
  fill_random(*r, rng, 30, {17});
  return r;
}

// Central differences of `objective` at the `top` largest-gradient coordinates of ps; skips
// coordinates at a ReLU kink (the two step sizes, or the one-sided differences, disagree) and
// gradients at fp32 noise. Returns how many were compared.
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

}  // namespace

// ---- the squashed Gaussian ----------------------------------------------------------------------

// log pi against the density written out in double (Normal log-density of u minus
// log(1 - tanh(u)^2)), and the bounded log-std.
TEST(SquashedGaussian, LogProbMatchesTheDensity) {
  const int n = 6, A = 4;
  Rng rng(3, 1);
  std::vector<float> raw(n * 2 * A), eps(n * A), a(n * A), logp(n), u(n * A), sd(n * A);
  for (float& v : raw) v = 3.f * (2.f * rng.uniform() - 1.f);
  for (float& v : eps) v = static_cast<float>(rng.normal());
  const SquashedGaussian sg;
  sg.forward(a.data(), logp.data(), u.data(), sd.data(), raw.data(), eps.data(), n, A);
  for (int i = 0; i < n; ++i) {
    double want = 0;
    for (int j = 0; j < A; ++j) {
      const double mu = raw[i * 2 * A + j], r = raw[i * 2 * A + A + j];
      const double log_std = -10.0 + 6.0 * (std::tanh(r) + 1.0);
      EXPECT_GE(log_std, -10.0);
      EXPECT_LE(log_std, 2.0);
      const double s = std::exp(log_std), uu = mu + s * eps[i * A + j];
      EXPECT_NEAR(u[i * A + j], uu, 1e-5 * (1 + std::fabs(uu)));
      EXPECT_NEAR(a[i * A + j], std::tanh(uu), 1e-6);
      const double t = std::tanh(uu);
      // log(1 - tanh^2) in double loses precision for |u| > ~8; these stay below.
      want += -0.5 * eps[i * A + j] * eps[i * A + j] - log_std - 0.5 * std::log(2 * M_PI) - std::log(1 - t * t);
    }
    EXPECT_NEAR(logp[i], want, 2e-4 * (1 + std::fabs(want))) << i;
  }
  // The mean action is tanh(mu).
  std::vector<float> mean(n * A);
  SquashedGaussian::mean_action(mean.data(), raw.data(), n, A);
  EXPECT_FLOAT_EQ(mean[1 * A + 1], std::tanh(raw[1 * 2 * A + 1]));
}

// L = sum R1 a + sum R2 log pi against central differences in every raw input.
TEST(SquashedGaussian, GradientMatchesDifferences) {
  const int n = 5, A = 4;
  Rng rng(4, 2);
  std::vector<float> raw(n * 2 * A), eps(n * A), r1(n * A), r2(n);
  for (float& v : raw) v = 1.5f * (2.f * rng.uniform() - 1.f);
  for (float& v : eps) v = static_cast<float>(rng.normal());
  for (float& v : r1) v = 2.f * rng.uniform() - 1.f;
  for (float& v : r2) v = 2.f * rng.uniform() - 1.f;
  SquashedGaussian sg;
  sg.log_std_min = -5.f;  // std up to e^2: the sample moves with the log-std visibly
  auto loss = [&] {
    std::vector<float> a(n * A), logp(n);
    sg.forward(a.data(), logp.data(), nullptr, nullptr, raw.data(), eps.data(), n, A);
    double l = 0;
    for (int i = 0; i < n * A; ++i) l += double(r1[i]) * a[i];
    for (int i = 0; i < n; ++i) l += double(r2[i]) * logp[i];
    return l;
  };
  std::vector<float> a(n * A), logp(n), u(n * A), sd(n * A), draw(n * 2 * A);
  sg.forward(a.data(), logp.data(), u.data(), sd.data(), raw.data(), eps.data(), n, A);
  sg.backward(draw.data(), r1.data(), r2.data(), raw.data(), eps.data(), a.data(), sd.data(), n, A);
  for (size_t i = 0; i < raw.size(); ++i) {
    const float r0 = raw[i], h = 1e-2f;
    raw[i] = r0 + h;
    const double up = loss();
    raw[i] = r0 - h;
    const double down = loss();
    raw[i] = r0;
    const double fd = (up - down) / (2.0 * h);
    EXPECT_NEAR(draw[i], fd, 2e-3 * (1 + std::fabs(fd))) << "raw[" << i << "]";
  }
}

// ---- agent objectives -----------------------------------------------------------------------

class DrqObjectives : public ::testing::TestWithParam<std::string> {};

TEST_P(DrqObjectives, CriticGradientMatchesDifferences) {
  DrqConfig cfg = tiny(GetParam());
  DrqAgent agent(cfg);
  auto replay = random_replay(cfg, "hands_drq_fd_critic.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  DrqMetrics m;
  agent.critic_target(m);
  auto objective = [&] {
    DrqMetrics mm;
    return agent.critic_loss_backward(mm);
  };
  objective();
  auto stores = agent.stores();
  const auto names = agent.store_names();
  int compared = 0, checked = 0;
  for (size_t s = 0; s < stores.size(); ++s) {
    if (!(names[s].rfind("encoder_", 0) == 0 && names[s].find("_target") == std::string::npos) && names[s] != "critic") continue;
    const std::vector<float> g(stores[s]->grads(), stores[s]->grads() + stores[s]->size());
    compared += compare_with_differences(*stores[s], g, 12, objective, GetParam() + " " + names[s]);
    ++checked;
  }
  EXPECT_GT(compared, 5 * checked) << GetParam();
}

// The actor objective through the squashing, after a critic step so Q depends on the action.
TEST_P(DrqObjectives, ActorGradientMatchesDifferences) {
  DrqConfig cfg = tiny(GetParam());
  DrqAgent agent(cfg);
  auto replay = random_replay(cfg, "hands_drq_fd_actor.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  agent.update_from_batch(0);
  agent.gather(*replay, rng, 1);
  auto objective = [&] {
    DrqMetrics mm;
    return agent.actor_loss_backward(mm);
  };
  objective();
  ParamStore& ps = *agent.stores()[static_cast<size_t>(agent.num_cameras())];  // actor
  ASSERT_EQ(agent.store_names()[static_cast<size_t>(agent.num_cameras())], "actor");
  const std::vector<float> g(ps.grads(), ps.grads() + ps.size());
  EXPECT_GT(compare_with_differences(ps, g, 24, objective, GetParam() + " actor"), 10);
}

// The temperature objective mean(alpha (-log pi - target_entropy)) in log_alpha, log pi fixed.
TEST_P(DrqObjectives, TemperatureGradientMatchesDifferences) {
  DrqConfig cfg = tiny(GetParam());
  DrqAgent agent(cfg);
  auto replay = random_replay(cfg, "hands_drq_fd_alpha.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  DrqMetrics m;
  agent.critic_target(m);
  agent.critic_loss_backward(m);
  agent.actor_loss_backward(m);
  auto objective = [&] {
    DrqMetrics mm;
    return agent.alpha_loss_backward(mm);
  };
  objective();
  ParamStore& ps = *agent.stores().back();
  ASSERT_EQ(agent.store_names().back(), "log_alpha");
  const float g = ps.grads()[0];
  EXPECT_NEAR(agent.alpha(), 0.1f, 1e-7);
  EXPECT_NEAR(agent.target_entropy(), -4.f, 0);
  const float p0 = ps.params()[0], h = 1e-3f;
  ps.params()[0] = p0 + h;
  const double up = objective();
  ps.params()[0] = p0 - h;
  const double down = objective();
  ps.params()[0] = p0;
  EXPECT_NEAR(g, (up - down) / (2.0 * h), 1e-4 * (1 + std::fabs(g)));
  // d/d log_alpha = alpha (entropy - target): at init (std e^-4, entropy about -10 < -4) it is
  // negative, so the step raises alpha towards more exploration, as SAC's temperature should.
  EXPECT_EQ(g > 0, m.entropy > agent.target_entropy());
  EXPECT_LT(m.entropy, agent.target_entropy());
}

INSTANTIATE_TEST_SUITE_P(Presets, DrqObjectives, ::testing::Values("h+p", "h+3+p"),
                         [](const auto& p) { return p.param == "h+p" ? std::string("HP") : std::string("H3P"); });

// ---- batch: augmentation, aug=none, timeout_terminal ----------------------------------------------

TEST(Drq, AugmentationAndTerminalsInTheBatch) {
  for (bool augment : {true, false}) {
    DrqConfig cfg = tiny("h+p");
    cfg.augment = augment;
    cfg.timeout_terminal = true;
    cfg.episode_steps = 10;
    cfg.batch = 16;
    DrqAgent agent(cfg);
    auto replay = random_replay(cfg, "hands_drq_batch.bin");
    Rng rng(9, 9);
    agent.gather(*replay, rng, 4);
    const auto in = agent.batch_inputs();
    const size_t half = size_t(cfg.batch) * 24 * 24 * 9;
    const bool same_obs = std::equal(in.obs[0], in.obs[0] + half, in.obs[0] + half);
    const bool same_next = std::equal(in.next[0], in.next[0] + half, in.next[0] + half);
    // Two independent shifts per sample differ (random frames); aug=none repeats the frame.
    EXPECT_EQ(same_obs, !augment);
    EXPECT_EQ(same_next, !augment);
    // Re-gather with the same sampler state: the terminal rule from the replay's episode starts.
    Rng rng2(9, 9);
    std::vector<ReplaySample> idx(static_cast<size_t>(cfg.batch));
    replay->sample(rng2, cfg.batch, idx.data());
    int terminal = 0;
    for (int i = 0; i < cfg.batch; ++i) {
      const int64_t next = replay->next_seq(idx[size_t(i)].env, idx[size_t(i)].seq);
      const bool last = next - replay->episode_first(idx[size_t(i)].env, next) >= 10;
      EXPECT_EQ(in.discount[i], last ? 0.f : replay->bootstrap_discount()) << i;
      terminal += last;
    }
    // Both kinds occur in the batch (random episodes of 13-30 steps against a limit of 10).
    EXPECT_GT(terminal, 0);
    EXPECT_LT(terminal, cfg.batch);
  }
}

// Bit-identical updates (and actions) for 1 and 2 threads.
TEST(Drq, UpdatesAreIdenticalForOneAndTwoThreads) {
  std::vector<float> params[2];
  std::vector<float> actions[2];
  for (int threads = 1; threads <= 2; ++threads) {
    ThreadLimit limit(threads);
    DrqConfig cfg = tiny("h+3+p");
    cfg.batch = 9;  // more than one weight-gradient chunk of 4
    DrqAgent agent(cfg);
    auto replay = random_replay(cfg, "hands_drq_threads.bin");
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
    std::vector<float> p(2 * 3 * 4, 0.1f), a(8);
    agent.act(a.data(), frames.data(), p.data(), 2, 0, false, 77);
    actions[threads - 1] = a;
  }
  EXPECT_EQ(params[0], params[1]);
  EXPECT_EQ(actions[0], actions[1]);
}

// The actor's loss never reaches the shared convs; the critic's does; the target moves by tau.
TEST(Drq, WhoTrainsWhat) {
  DrqConfig cfg = tiny("h+p");
  DrqAgent agent(cfg);
  auto replay = random_replay(cfg, "hands_drq_who.bin");
  Rng rng(2, 2);
  agent.gather(*replay, rng, 0);
  auto stores = agent.stores();  // encoder_h, actor, critic, encoder_h_target, critic_target, log_alpha
  const std::vector<float> enc0(stores[0]->params(), stores[0]->params() + stores[0]->size());
  DrqMetrics m;
  agent.critic_target(m);
  agent.critic_loss_backward(m);
  agent.critic_step();
  const std::vector<float> enc1(stores[0]->params(), stores[0]->params() + stores[0]->size());
  EXPECT_NE(enc0, enc1);
  agent.actor_loss_backward(m);
  agent.alpha_loss_backward(m);
  agent.actor_alpha_step();
  EXPECT_EQ(enc1, std::vector<float>(stores[0]->params(), stores[0]->params() + stores[0]->size()));
  const std::vector<float> tgt0(stores[3]->params(), stores[3]->params() + stores[3]->size());
  agent.soft_update();
  for (size_t i = 0; i < tgt0.size(); i += 97) {
    EXPECT_NEAR(stores[3]->params()[i], 0.99f * tgt0[i] + 0.01f * enc1[i], 1e-6f) << i;
  }
  // Acting: eval is deterministic tanh(mu); a sample differs from it and lies in (-1, 1).
  std::vector<const uint8_t*> frames;
  for (int f = 0; f < 3; ++f) frames.push_back(replay->stack_frame(0, 5, 0, f));
  std::vector<float> p(12, 0.f), a(4), b(4), c(4);
  agent.act(a.data(), frames.data(), p.data(), 1, 0, true, 1);
  agent.act(b.data(), frames.data(), p.data(), 1, 0, true, 2);
  agent.act(c.data(), frames.data(), p.data(), 1, 0, false, 3);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  for (float v : c) EXPECT_LT(std::fabs(v), 1.f);
}

// ---- golden ---------------------------------------------------------------------------------------

namespace {

const std::string kGolden = std::string(HANDS_SOURCE_DIR) + "/tests/data/golden/";

std::vector<float> npy_f32(const std::string& path) { return read_npy(path).f32(path); }

void check_golden(const std::string& preset) {
  const std::string dir = kGolden + "drq-" + preset, in = dir + "/input", ex = dir + "/expected";
  const nlohmann::json man = nlohmann::json::parse(read_file(in + "/manifest.json"));
  const auto& j = man.at("config");
  DrqConfig cfg = drq_preset(j.at("preset").get<std::string>());
  ASSERT_EQ(cfg.cameras, j.at("cameras").get<std::vector<std::string>>());
  cfg.height = j.at("height");
  cfg.width = j.at("width");
  cfg.frame_stack = j.at("frame_stack");
  cfg.proprio_dim = j.at("proprio_dim");
  cfg.action_dim = j.at("action_dim");
  cfg.feature_dim = j.at("feature_dim");
  cfg.hidden = j.at("hidden");
  cfg.filters = j.at("filters");
  cfg.encoder_layers = j.at("encoder_layers");
  cfg.batch = j.at("batch");
  cfg.lr = j.at("lr");
  cfg.tau = j.at("tau");
  cfg.init_temperature = j.at("init_temperature");
  cfg.policy.log_std_min = j.at("log_std_min");
  cfg.policy.log_std_max = j.at("log_std_max");
  cfg.max_act_batch = 1;
  DrqAgent agent(cfg);
  auto stores = agent.stores();
  const std::vector<tools::TensorRef> tensors = tools::drq_tensors(agent);
  std::set<std::string> ours, theirs;
  for (const auto& t : tensors) ours.insert(t.name);
  for (const auto& t : man.at("tensors")) theirs.insert(t.at("name").get<std::string>());
  ASSERT_EQ(ours, theirs);
  for (const auto& t : tensors) {
    const NpyArray a = read_npy(in + "/" + t.name + ".npy");
    ASSERT_EQ(a.shape, t.shape) << t.name;
    tools::from_torch(*stores[size_t(t.store)], t, a.f32(t.name).data());
  }
  // The batch: images (2B, 3F, H, W) -> ours (2B, H, W, 3F).
  const int B = cfg.batch, H = cfg.height, W = cfg.width, CH = 3 * cfg.frame_stack;
  DrqAgent::BatchInputs bi = agent.batch_inputs();
  for (size_t c = 0; c < cfg.cameras.size(); ++c) {
    for (int which = 0; which < 2; ++which) {
      const std::string name = (which ? "batch.next_obs_" : "batch.obs_") + cfg.cameras[c];
      const std::vector<uint8_t> v = read_npy(in + "/" + name + ".npy").u8(name);
      ASSERT_EQ(v.size(), size_t(2 * B * CH * H * W)) << name;
      uint8_t* dst = which ? bi.next[c] : bi.obs[c];
      for (int b = 0; b < 2 * B; ++b)
        for (int ch = 0; ch < CH; ++ch)
          for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
              dst[((size_t(b) * H + y) * W + x) * CH + ch] = v[((size_t(b) * CH + ch) * H + y) * W + x];
    }
  }
  auto load = [&](const std::string& name, float* dst, size_t n) {
    const std::vector<float> v = npy_f32(in + "/batch." + name + ".npy");
    ASSERT_EQ(v.size(), n) << name;
    std::copy(v.begin(), v.end(), dst);
  };
  const size_t FP = size_t(cfg.frame_stack * cfg.proprio_dim), A = size_t(cfg.action_dim);
  load("p_obs", bi.p_obs, B * FP);
  load("p_next", bi.p_next, B * FP);
  load("action", bi.action, B * A);
  load("reward", bi.reward, size_t(B));
  load("discount", bi.discount, size_t(B));
  load("eps_target", bi.eps_target, 2 * B * A);
  load("eps_actor", bi.eps_actor, B * A);

  // The update, stage by stage, keeping the gradients each optimiser steps with.
  std::vector<std::vector<float>> grads(stores.size());
  auto keep = [&](size_t s) { grads[s].assign(stores[s]->grads(), stores[s]->grads() + stores[s]->size()); };
  const size_t C = cfg.cameras.size();
  DrqMetrics m;
  agent.critic_target(m);
  agent.critic_loss_backward(m);
  for (size_t c = 0; c < C; ++c) keep(c);
  keep(C + 1);
  agent.critic_step();
  agent.actor_loss_backward(m);
  agent.alpha_loss_backward(m);
  keep(C);
  keep(stores.size() - 1);
  agent.actor_alpha_step();
  agent.soft_update();

  // Tolerances as the DrQ-v2 golden test (test_golden.cpp): losses 1e-5 relative, gradients 1e-5
  // of the tensor's largest, parameters after the Adam step 2.5e-7 absolute (2 lr where the
  // gradient is at the rounding floor: the step's sign is then undetermined).
  const std::vector<float> want = npy_f32(ex + "/losses.npy");
  ASSERT_EQ(want.size(), 7u);
  const double got[7] = {m.critic_loss, m.actor_loss, m.alpha_loss, m.q_mean, m.target_mean, m.entropy, agent.alpha()};
  const char* loss_names[7] = {"critic_loss", "actor_loss", "alpha_loss", "q_mean", "target_mean", "entropy", "alpha"};
  for (int i = 0; i < 7; ++i) EXPECT_NEAR(got[i], want[i], 1e-5 * std::fabs(want[i]) + 1e-6) << preset << " " << loss_names[i];

  double worst_grad = 0, worst_param = 0;
  int floor_steps = 0;
  for (const auto& t : tensors) {
    const std::vector<float> p = tools::to_torch(*stores[size_t(t.store)], t);
    const std::vector<float> p_want = npy_f32(ex + "/" + t.name + ".npy");
    ASSERT_EQ(p.size(), p_want.size()) << t.name;
    const std::string gfile = ex + "/grad." + t.name + ".npy";
    std::vector<float> g_want;
    double g_tol = 0;
    if (fs::exists(gfile)) {
      g_want = npy_f32(gfile);
      // The kept gradients, in PyTorch's layout: a store whose grads are the kept copy.
      ParamStore& ps = *stores[size_t(t.store)];
      std::vector<float> saved(ps.grads(), ps.grads() + ps.size());
      std::copy(grads[size_t(t.store)].begin(), grads[size_t(t.store)].end(), ps.grads());
      const std::vector<float> g = tools::to_torch(ps, t, true);
      std::copy(saved.begin(), saved.end(), ps.grads());
      double g_max = 0;
      for (float v : g_want) g_max = std::max(g_max, double(std::fabs(v)));
      // Winograd F(4x4) (the fp32 default for conv2-4) amplifies rounding: the gradient tolerance
      // is scaled by 5 as in the DrQ-v2 golden test (test_golden.cpp says why); a parameter whose
      // gradient is within that tolerance of 0 may take Adam's step either way (the floor branch).
      g_tol = (kernels::conv_algo() == kernels::ConvAlgo::winograd4 ? 5.0 : 1.0) * 1e-5 * g_max + 1e-9;
      for (size_t i = 0; i < g.size(); ++i) {
        const double e = std::fabs(double(g[i]) - g_want[i]);
        ASSERT_LE(e, g_tol) << preset << " grad " << t.name << "[" << i << "] " << g[i] << " vs " << g_want[i];
        worst_grad = std::max(worst_grad, e / (g_max + 1e-30));
      }
    } else {
      ASSERT_TRUE(t.name.find("_target") != std::string::npos) << "no gradient file for " << t.name;
    }
    for (size_t i = 0; i < p.size(); ++i) {
      const double e = std::fabs(double(p[i]) - p_want[i]);
      if (!g_want.empty() && std::fabs(g_want[i]) <= g_tol) {
        floor_steps += e > 2.5e-7;
        ASSERT_LE(e, 2 * cfg.lr + 1e-6) << preset << " " << t.name << "[" << i << "]";
      } else {
        ASSERT_LE(e, 2.5e-7) << preset << " " << t.name << "[" << i << "] " << p[i] << " vs " << p_want[i];
        worst_param = std::max(worst_param, e);
      }
    }
  }
  std::printf("drq %s: max grad err %.2e of the tensor's max, max param err %.2e, %d elements at the "
              "gradient floor stepped apart\n", preset.c_str(), worst_grad, worst_param, floor_steps);
}

}  // namespace

TEST(DrqGolden, HandCamera) { check_golden("h+p"); }
TEST(DrqGolden, TwoCameras) { check_golden("h+3+p"); }

}  // namespace hands::learn
