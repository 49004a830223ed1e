// SAC's tanh-squashed diagonal Gaussian policy head (DrQ, Kostrikov et al. 2020): the actor MLP
// emits raw (n, 2A) = [mu | r]; the log-std is bounded through tanh,
//   log_std = lo + (hi - lo) (tanh(r) + 1) / 2   (DrQ: [lo, hi] = [-10, 2]),
// the sample is reparameterised, u = mu + exp(log_std) eps with eps ~ N(0, 1), and squashed,
// a = tanh(u). Its log-probability (PyTorch's TransformedDistribution(Normal, TanhTransform)
// with the cached pre-image u, summed over the A dimensions) is
//   log pi(a) = sum_j [ -eps_j^2 / 2 - log_std_j - log(2 pi) / 2 - 2 (log 2 - u_j - softplus(-2 u_j)) ],
// the last term being log(1 - tanh(u)^2) in a form that does not round to log(0).
// The mean action is tanh(mu).
//
// Scalar code: the head is (n, A) with A = 4, a few hundred values per update.
#pragma once

namespace hands::learn {

struct SquashedGaussian {
  float log_std_min = -10.f, log_std_max = 2.f;

  // From raw (n, 2A) and eps (n, A): a (n, A), logp (n) (may be null), and for the backward u
  // (n, A) and std (n, A) (may be null when no backward follows).
  void forward(float* a, float* logp, float* u, float* std, const float* raw, const float* eps,
               int n, int action_dim) const;
  // draw (n, 2A) = d L / d raw, given da (n, A) = d L / d a (may be null) and dlogp (n) =
  // d L / d log pi (may be null), at the forward's raw, eps, a and std. The Gaussian part of log pi
  // is -eps^2 / 2 - log_std at a fixed eps (u - mu = std eps), so log pi depends on mu only through
  // the squashing term and on log_std through that term and -log_std.
  void backward(float* draw, const float* da, const float* dlogp, const float* raw,
                const float* eps, const float* a, const float* std, int n, int action_dim) const;
  // The deterministic action tanh(mu) (n, A) from raw (n, 2A).
  static void mean_action(float* a, const float* raw, int n, int action_dim);
};

}  // namespace hands::learn
