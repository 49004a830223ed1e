// Adam over one flat buffer and orthogonal initialisation.
#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::kernels {

void adam_step(float* p, float* m, float* v, const float* g, size_t n, const AdamConfig& cfg,
               int64_t step, const Table& k) {
  if (step < 1) throw Error("adam_step: step counts from 1");
  // PyTorch: step_size = lr / (1 - beta1^t); denom = sqrt(v) / sqrt(1 - beta2^t) + eps.
  const double t = static_cast<double>(step);
  const double bc1 = 1.0 - std::pow(cfg.beta1, t);
  const double bc2 = 1.0 - std::pow(cfg.beta2, t);
  const AdamStep s{static_cast<float>(cfg.lr),
                   static_cast<float>(cfg.beta1),
                   static_cast<float>(cfg.beta2),
                   static_cast<float>(cfg.eps),
                   static_cast<float>(1.0 - cfg.beta1),
                   static_cast<float>(1.0 - cfg.beta2),
                   static_cast<float>(cfg.lr / bc1),
                   static_cast<float>(std::sqrt(bc2))};
  constexpr size_t kChunk = size_t{1} << 16;  // a multiple of every vector width
  const size_t chunks = (n + kChunk - 1) / kChunk;
  tbb::parallel_for(size_t{0}, chunks, [&](size_t c) {
    const size_t i0 = c * kChunk, len = std::min(kChunk, n - i0);
    k.adam(p + i0, m + i0, v + i0, g + i0, len, s);
  });
}

void orthogonal_init(float* w, int rows, int cols, float gain, uint64_t seed, uint64_t stream) {
  if (rows < 1 || cols < 1) throw Error("orthogonal_init: rows and cols must be >= 1");
  // As torch.nn.init.orthogonal_: QR of a Gaussian (tall) matrix, Q's columns signed by
  // diag(R), transposed back when the weight is wide.
  const bool wide = rows < cols;
  const int m = wide ? cols : rows, nq = wide ? rows : cols;
  Rng rng(seed, stream);
  Eigen::MatrixXd a(m, nq);
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < nq; ++j) a(i, j) = rng.normal();
  }
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(m, nq);
  for (int j = 0; j < nq; ++j) {
    if (qr.matrixQR()(j, j) < 0.0) q.col(j) *= -1.0;
  }
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const double x = wide ? q(c, r) : q(r, c);
      w[static_cast<size_t>(r) * cols + c] = static_cast<float>(gain * x);
    }
  }
}

}  // namespace hands::kernels
