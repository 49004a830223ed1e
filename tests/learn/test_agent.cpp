// The DrQ-v2 agent: finite-difference check of the whole critic objective (both Q heads' MSE,
// the VIB's KL through the reparameterisation, the l2 loss) with respect to every kind of
// parameter, determinism across thread counts, presets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/threads.hpp"
#include "learn/agents/drqv2.hpp"
#include "tests/learn/replay_util.hpp"

namespace hands::learn {

namespace {

using test::random_replay;

AgentConfig tiny(const std::string& preset) {
  AgentConfig c;
  c.spec = agent_preset(preset, task_regularisers("button-press"));
  // Large enough betas that the KL term matters in the gradient.
  for (float& b : c.spec.vib_beta) b = b >= 0 ? 0.5f : b;
  // alpha / B = 20: the l2 term's gradient comparable to the critic's in the l2 camera.
  if (c.spec.l2_from >= 0) c.spec.l2_alpha = 100.0f;
  c.height = c.width = 24;
  c.feature_dim = 6;
  c.hidden = 16;
  c.filters = 8;
  c.batch = 5;
  c.max_act_batch = 4;
  c.seed = 3;
  return c;
}


// Compares the analytic gradient g (a copy of ps's gradients) at the `top` largest coordinates
// with central differences of `objective`; returns how many coordinates were compared.
// Two step sizes: where they disagree a ReLU kink lies inside the step and the coordinate is
// skipped; where the one-sided differences disagree a kink sits at the point itself (a ReLU
// input exactly 0, e.g. a second layer's bias when every first-layer unit of a sample is off:
// the central difference then averages the two slopes at every step size) and it is skipped
// too; fp32 noise makes tiny gradients meaningless, so those are skipped as well.
template <class Objective>
int compare_with_differences(ParamStore& ps, const std::vector<float>& g, int top,
                             Objective objective, const std::string& what) {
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
    const float hs[2] = {2e-3f, 1e-3f};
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

// Checks d objective / d theta at a few coordinates of every store against central differences.
void check_critic_gradient(const std::string& preset, int hidden = 16, int batch = 5) {
  AgentConfig cfg = tiny(preset);
  cfg.hidden = hidden;
  cfg.batch = batch;
  Agent agent(cfg);
  auto replay = random_replay(cfg, ("hands_agent_fd_" + std::to_string(std::hash<std::string>()(preset)) + ".bin").c_str());
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  UpdateMetrics m;
  agent.critic_target(1000, 0, m);
  // The l2 loss stops the gradient at its target camera: differentiate that camera's store
  // without the l2 term.
  bool skip_l2 = false;
  auto objective = [&] {
    UpdateMetrics mm;
    const double total = agent.critic_loss_backward(0, mm);
    return skip_l2 ? total - mm.l2_weighted : total;
  };
  objective();
  auto stores = agent.stores();
  const auto names = agent.store_names();
  // Encoders and the critic receive the critic objective's gradient (actor and target do not).
  std::vector<int> checked;
  for (int s = 0; s < static_cast<int>(stores.size()); ++s) {
    if (names[s] == "actor" || names[s] == "critic_target") continue;
    checked.push_back(s);
  }
  std::vector<std::vector<float>> grads;
  for (int s : checked) grads.emplace_back(stores[s]->grads(), stores[s]->grads() + stores[s]->size());
  int compared = 0;
  for (size_t k = 0; k < checked.size(); ++k) {
    skip_l2 = cfg.spec.l2_from >= 0 && checked[k] == cfg.spec.l2_to;
    compared += compare_with_differences(*stores[checked[k]], grads[k], 12, objective,
                                         preset + " store " + names[checked[k]]);
  }
  EXPECT_GT(compared, 10 * static_cast<int>(checked.size()) / 2) << preset;
}

}  // namespace

TEST(Agent, CriticGradientPlain) { check_critic_gradient("h+3+p"); }
TEST(Agent, CriticGradientWithBothVibs) { check_critic_gradient("h+3+p+vibh+vib3"); }
TEST(Agent, CriticGradientWithL2) { check_critic_gradient("h+3+p+l2"); }
TEST(Agent, CriticGradientProprioOnly) { check_critic_gradient("p"); }
// Sizes past the kernels' register tiles, as training uses.
TEST(Agent, CriticGradientWideLayers) { check_critic_gradient("p", 256, 64); }

// The actor objective against central differences (after a critic step so Q depends on a).
void check_actor_gradient(const std::string& preset, int hidden, int batch) {
  AgentConfig cfg = tiny(preset);
  cfg.hidden = hidden;
  cfg.batch = batch;
  Agent agent(cfg);
  auto replay = random_replay(cfg, "hands_agent_actor_fd.bin");
  Rng rng(7, 7);
  agent.gather(*replay, rng, 0);
  agent.update_from_batch(1000, 0);
  UpdateMetrics m;
  agent.critic_target(1000, 1, m);
  agent.critic_loss_backward(1, m);  // fills the batch's representation
  auto objective = [&] {
    UpdateMetrics mm;
    return agent.actor_loss_backward(1000, 1, mm);
  };
  objective();
  ParamStore& ps = *agent.stores()[agent.stores().size() - 3];
  const std::vector<float> g(ps.grads(), ps.grads() + ps.size());
  const int compared = compare_with_differences(ps, g, 20, objective, preset + " actor");
  EXPECT_GT(compared, 10);
}

TEST(Agent, ActorGradient) { check_actor_gradient("h+3+p+vib3", 16, 5); }
TEST(Agent, ActorGradientWideLayers) { check_actor_gradient("p", 256, 64); }

TEST(Agent, UpdatesAreIdenticalForOneAndTwoThreads) {
  std::vector<float> params[2];
  for (int threads = 1; threads <= 2; ++threads) {
    ThreadLimit limit(threads);
    AgentConfig cfg = tiny("h+3+p+vib3");
    Agent agent(cfg);
    auto replay = random_replay(cfg, "hands_agent_threads.bin");
    Rng rng(1, 1);
    for (int u = 0; u < 3; ++u) agent.update(*replay, rng, 100 + u, u);
    for (ParamStore* ps : agent.stores()) params[threads - 1].insert(params[threads - 1].end(), ps->params(), ps->params() + ps->size());
  }
  EXPECT_EQ(params[0], params[1]);
}

// Every layer starts from its own random draws (PyTorch draws each layer from one sequential
// generator, so its layers are independent). Under the previous stream scheme hand conv 4 and
// third-person conv 2 were bit-identical (cosine 1), third-person conv 1 matched hand conv 3's
// leading columns (mean row cosine 0.92) and q1's output row matched a row of q2's middle layer
// (|cos| 0.67). Compares every row of every weight matrix (PyTorch layout) with every row of
// every other, over their common leading length k, against a bound independent rows stay
// under: max(0.5, 6 / sqrt(k)) (six standard deviations of a random cosine at length k).
TEST(Agent, LayersStartFromIndependentDraws) {
  AgentConfig cfg = tiny("h+3+p");
  cfg.height = cfg.width = 84;
  cfg.filters = 32;
  cfg.feature_dim = 50;
  cfg.hidden = 256;
  cfg.batch = 2;
  cfg.max_act_batch = 1;
  Agent agent(cfg);
  auto stores = agent.stores();
  struct Layer {
    std::string name;
    int rows, cols;
    std::vector<float> w;  // (rows, cols)
  };
  std::vector<Layer> layers;
  for (int c = 0; c < agent.num_cameras(); ++c) {
    const ParamStore& ps = *stores[c];
    const std::string cam = cfg.spec.cameras[c];
    const auto& convs = agent.encoder(c).convs();
    for (size_t i = 0; i < convs.size(); ++i) {
      const auto& d = convs[i].dims;
      Layer l{cam + ".conv" + std::to_string(i + 1), d.cout, 9 * d.cin, {}};
      l.w.resize(static_cast<size_t>(l.rows) * l.cols);
      const float* w = ps.params() + convs[i].w;  // (3, 3, Cin, Cout)
      for (int co = 0; co < d.cout; ++co) {
        for (int ci = 0; ci < d.cin; ++ci) {
          for (int k = 0; k < 9; ++k) {
            l.w[static_cast<size_t>(co) * l.cols + ci * 9 + k] =
                w[(static_cast<size_t>(k) * d.cin + ci) * d.cout + co];
          }
        }
      }
      layers.push_back(std::move(l));
    }
    const Linear& fc = agent.trunk(c).fc();
    const float* tw = ps.params() + fc.w;
    layers.push_back({cam + ".trunk", fc.out, fc.in,
                      std::vector<float>(tw, tw + static_cast<size_t>(fc.out) * fc.in)});
  }
  auto add_mlp = [&](const Mlp& m, const ParamStore& ps, const std::string& name) {
    for (int i = 0; i < 3; ++i) {
      const Linear& l = m.layer(i);
      const float* lw = ps.params() + l.w;
      layers.push_back({name + ".l" + std::to_string(i + 1), l.out, l.in,
                        std::vector<float>(lw, lw + static_cast<size_t>(l.out) * l.in)});
    }
  };
  const size_t n_cams = static_cast<size_t>(agent.num_cameras());
  add_mlp(agent.actor(), *stores[n_cams], "actor");
  add_mlp(agent.q(0, false), *stores[n_cams + 1], "q1");
  add_mlp(agent.q(1, false), *stores[n_cams + 1], "q2");

  double worst_excess = -1;
  std::string worst;
  for (size_t a = 0; a < layers.size(); ++a) {
    for (size_t b = a + 1; b < layers.size(); ++b) {
      const Layer &la = layers[a], &lb = layers[b];
      const int k = std::min(la.cols, lb.cols);
      if (k < 16) continue;  // too short for a cosine to mean anything
      const double bound = std::max(0.5, 6.0 / std::sqrt(double(k)));
      double max_cos = 0;
      for (int i = 0; i < la.rows; ++i) {
        const float* x = &la.w[static_cast<size_t>(i) * la.cols];
        double xx = 0;
        for (int t = 0; t < k; ++t) xx += double(x[t]) * x[t];
        for (int j = 0; j < lb.rows; ++j) {
          const float* y = &lb.w[static_cast<size_t>(j) * lb.cols];
          double xy = 0, yy = 0;
          for (int t = 0; t < k; ++t) {
            xy += double(x[t]) * y[t];
            yy += double(y[t]) * y[t];
          }
          max_cos = std::max(max_cos, std::fabs(xy) / std::sqrt(xx * yy + 1e-300));
        }
      }
      EXPECT_LT(max_cos, bound) << la.name << " vs " << lb.name << " over " << k << " columns";
      if (max_cos - bound > worst_excess) {
        worst_excess = max_cos - bound;
        worst = la.name + " vs " + lb.name + ": max |cos| " + std::to_string(max_cos) +
                " (bound " + std::to_string(bound) + ", k " + std::to_string(k) + ")";
      }
    }
  }
  std::printf("closest to its bound: %s\n", worst.c_str());
  EXPECT_EQ(layers.size(), 2u * 5 + 9);
}

TEST(Agent, PresetsAndStd) {
  for (const auto& name : agent_preset_names()) {
    const AgentSpec s = agent_preset(name, task_regularisers("soccer"));
    EXPECT_EQ(s.vib_beta.size(), s.cameras.size()) << name;
  }
  EXPECT_FLOAT_EQ(agent_preset("h+3+p+vib3", task_regularisers("soccer")).vib_beta[1], 500.f);
  EXPECT_FLOAT_EQ(agent_preset("h+3+p+vib3", task_regularisers("button-press")).vib_beta[1], 10.f);
  EXPECT_FLOAT_EQ(agent_preset("h+3+p+vibh+vib3", task_regularisers("reach-hard")).vib_beta[0], 0.1f);
  EXPECT_FLOAT_EQ(agent_preset("3'+3+p+vib3", task_regularisers("handle-press-side")).vib_beta[1], 0.f);
  EXPECT_THROW(agent_preset("h+q", task_regularisers("soccer")), ArgError);
  AgentConfig cfg = tiny("p");
  Agent a(cfg);
  EXPECT_FLOAT_EQ(a.stddev(0), 1.0f);
  EXPECT_FLOAT_EQ(a.stddev(250000), 0.55f);
  EXPECT_FLOAT_EQ(a.stddev(10000000), 0.1f);
}

}  // namespace hands::learn
