#include "learn/nn/squashed_gaussian.hpp"

#include <cmath>
#include <cstddef>

namespace hands::learn {

namespace {

constexpr float kLog2 = 0.693147180559945309f;
constexpr float kHalfLog2Pi = 0.918938533204672742f;

// PyTorch's F.softplus (beta 1, threshold 20: the identity above it).
float softplus(float x) { return x > 20.f ? x : std::log1p(std::exp(x)); }
float sigmoid(float x) { return 1.f / (1.f + std::exp(-x)); }

}  // namespace

void SquashedGaussian::forward(float* a, float* logp, float* u, float* std_out, const float* raw,
                               const float* eps, int n, int action_dim) const {
  const int A = action_dim;
  const float half_range = 0.5f * (log_std_max - log_std_min);
  for (int i = 0; i < n; ++i) {
    const float* mu = raw + static_cast<size_t>(i) * 2 * A;
    const float* r = mu + A;
    float lp = 0;
    for (int j = 0; j < A; ++j) {
      const size_t at = static_cast<size_t>(i) * A + j;
      const float log_std = log_std_min + half_range * (std::tanh(r[j]) + 1.f);
      const float s = std::exp(log_std);
      const float uj = mu[j] + s * eps[at];
      a[at] = std::tanh(uj);
      if (u) u[at] = uj;
      if (std_out) std_out[at] = s;
      // Normal(mu, s).log_prob(u) as PyTorch forms it, minus the tanh Jacobian's log.
      const float d = uj - mu[j];
      lp += -(d * d) / (2.f * s * s) - log_std - kHalfLog2Pi - 2.f * (kLog2 - uj - softplus(-2.f * uj));
    }
    if (logp) logp[i] = lp;
  }
}

void SquashedGaussian::backward(float* draw, const float* da, const float* dlogp, const float* raw,
                                const float* eps, const float* a, const float* std_in, int n,
                                int action_dim) const {
  const int A = action_dim;
  const float half_range = 0.5f * (log_std_max - log_std_min);
  for (int i = 0; i < n; ++i) {
    const float* r = raw + static_cast<size_t>(i) * 2 * A + A;
    float* dmu = draw + static_cast<size_t>(i) * 2 * A;
    float* dr = dmu + A;
    const float gl = dlogp ? dlogp[i] : 0.f;
    for (int j = 0; j < A; ++j) {
      const size_t at = static_cast<size_t>(i) * A + j;
      // d log pi / d u = d/du [-2 (log 2 - u - softplus(-2u))] = 2 - 4 sigmoid(-2u) = 2 tanh(u).
      const float uj = raw[static_cast<size_t>(i) * 2 * A + j] + std_in[at] * eps[at];
      float du = gl * (2.f - 4.f * sigmoid(-2.f * uj));
      if (da) du += da[at] * (1.f - a[at] * a[at]);
      dmu[j] = du;
      // u = mu + exp(log_std) eps; log pi has -log_std directly.
      const float dlog_std = du * std_in[at] * eps[at] - gl;
      const float t = std::tanh(r[j]);
      dr[j] = dlog_std * half_range * (1.f - t * t);
    }
  }
}

void SquashedGaussian::mean_action(float* a, const float* raw, int n, int action_dim) {
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < action_dim; ++j) {
      a[static_cast<size_t>(i) * action_dim + j] = std::tanh(raw[static_cast<size_t>(i) * 2 * action_dim + j]);
    }
  }
}

}  // namespace hands::learn
