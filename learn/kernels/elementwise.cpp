// Elementwise ops, LayerNorm, concatenation and losses: memory-bound or tiny, so plain loops the
// compiler vectorises for the baseline ISA serve every kernel set.
#include <cmath>
#include <cstring>
#include <vector>

#include <emmintrin.h>
#include <tbb/parallel_for.h>

#include <algorithm>

#include "learn/kernels/kernels.hpp"

namespace hands::kernels {

namespace {

// Large elementwise passes (the encoder's ReLU gradients are ~14M values per layer at batch 256)
// run over fixed chunks in parallel; each element is computed alone, so results never depend on
// the thread count.
constexpr size_t kChunk = size_t{1} << 16;

template <class F>
void for_chunks(size_t n, F f) {
  if (n <= kChunk) {
    f(size_t{0}, n);
    return;
  }
  tbb::parallel_for(size_t{0}, (n + kChunk - 1) / kChunk, [&](size_t c) {
    f(c * kChunk, std::min(n, (c + 1) * kChunk));
  });
}

}  // namespace

void relu_forward(float* y, const float* x, size_t n) {
  for_chunks(n, [&](size_t b, size_t e) {
    const __m128 zero = _mm_setzero_ps();
    size_t i = b;
    // max(x, 0) returns 0 for NaN, like the scalar tail.
    for (; i + 4 <= e; i += 4) _mm_storeu_ps(y + i, _mm_max_ps(_mm_loadu_ps(x + i), zero));
    for (; i < e; ++i) y[i] = x[i] > 0.0f ? x[i] : 0.0f;
  });
}

// Branch-free with SSE2 masks (baseline x86-64): the compiler's code for the plain loop kept a
// data-dependent branch that mispredicts on half the elements of real gradients, which made the
// encoder's backward twice as slow as on constant data.
void relu_backward(float* dx, const float* dy, const float* y, size_t n) {
  for_chunks(n, [&](size_t b, size_t e) {
    const __m128 zero = _mm_setzero_ps();
    size_t i = b;
    for (; i + 4 <= e; i += 4) {
      const __m128 mask = _mm_cmpgt_ps(_mm_loadu_ps(y + i), zero);
      _mm_storeu_ps(dx + i, _mm_and_ps(mask, _mm_loadu_ps(dy + i)));
    }
    for (; i < e; ++i) dx[i] = y[i] > 0.0f ? dy[i] : 0.0f;
  });
}

// The bf16 y widened exactly to fp32 (its bits in the high half), then relu_backward's mask.
void relu_backward_bf16(float* dx, const float* dy, const uint16_t* y, size_t n) {
  for_chunks(n, [&](size_t b, size_t e) {
    const __m128 zero = _mm_setzero_ps();
    size_t i = b;
    for (; i + 4 <= e; i += 4) {
      const __m128i v = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(y + i));
      const __m128 yf = _mm_castsi128_ps(_mm_unpacklo_epi16(_mm_setzero_si128(), v));
      _mm_storeu_ps(dx + i, _mm_and_ps(_mm_cmpgt_ps(yf, zero), _mm_loadu_ps(dy + i)));
    }
    for (; i < e; ++i) {
      uint32_t bits = uint32_t{y[i]} << 16;
      float yf;
      std::memcpy(&yf, &bits, 4);
      dx[i] = yf > 0.0f ? dy[i] : 0.0f;
    }
  });
}

void tanh_forward(float* y, const float* x, size_t n) {
  for (size_t i = 0; i < n; ++i) y[i] = std::tanh(x[i]);
}

void tanh_backward(float* dx, const float* dy, const float* y, size_t n) {
  for (size_t i = 0; i < n; ++i) dx[i] = dy[i] * (1.0f - y[i] * y[i]);
}

void layernorm_forward(float* y, float* mean, float* rstd, const float* x, const float* gamma,
                       const float* beta, int batch, int n) {
  for (int b = 0; b < batch; ++b) {
    const float* xr = x + static_cast<size_t>(b) * n;
    float* yr = y + static_cast<size_t>(b) * n;
    // Two passes in double: n is small (50-100) and the variance must not cancel.
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += xr[i];
    const double mu = s / n;
    double ss = 0.0;
    for (int i = 0; i < n; ++i) ss += (xr[i] - mu) * (xr[i] - mu);
    const double rs = 1.0 / std::sqrt(ss / n + kLayerNormEps);  // biased variance, like PyTorch
    mean[b] = static_cast<float>(mu);
    rstd[b] = static_cast<float>(rs);
    for (int i = 0; i < n; ++i) {
      yr[i] = static_cast<float>((xr[i] - mu) * rs) * gamma[i] + beta[i];
    }
  }
}

void layernorm_backward(float* dx, float* dgamma, float* dbeta, const float* dy, const float* x,
                        const float* mean, const float* rstd, const float* gamma, int batch,
                        int n) {
  for (int b = 0; b < batch; ++b) {
    const float* xr = x + static_cast<size_t>(b) * n;
    const float* gr = dy + static_cast<size_t>(b) * n;
    float* dr = dx + static_cast<size_t>(b) * n;
    const float mu = mean[b], rs = rstd[b];
    // With xhat = (x - mu) rstd and g = dy * gamma:
    // dx = rstd (g - mean(g) - xhat mean(g xhat)).
    double sg = 0.0, sgx = 0.0;
    for (int i = 0; i < n; ++i) {
      const float xhat = (xr[i] - mu) * rs;
      const float g = gr[i] * gamma[i];
      sg += g;
      sgx += static_cast<double>(g) * xhat;
      dgamma[i] += gr[i] * xhat;
      dbeta[i] += gr[i];
    }
    const float mg = static_cast<float>(sg / n), mgx = static_cast<float>(sgx / n);
    for (int i = 0; i < n; ++i) {
      const float xhat = (xr[i] - mu) * rs;
      dr[i] = rs * (gr[i] * gamma[i] - mg - xhat * mgx);
    }
  }
}

void concat_rows(float* out, const ConcatPart* parts, int nparts, int batch) {
  int total = 0;
  for (int p = 0; p < nparts; ++p) total += parts[p].cols;
  for (int b = 0; b < batch; ++b) {
    float* o = out + static_cast<size_t>(b) * total;
    for (int p = 0; p < nparts; ++p) {
      std::memcpy(o, parts[p].data + static_cast<size_t>(b) * parts[p].cols,
                  sizeof(float) * parts[p].cols);
      o += parts[p].cols;
    }
  }
}

void concat_rows_backward(const ConcatGrad* parts, int nparts, const float* dout, int batch) {
  int total = 0;
  for (int p = 0; p < nparts; ++p) total += parts[p].cols;
  for (int b = 0; b < batch; ++b) {
    const float* g = dout + static_cast<size_t>(b) * total;
    for (int p = 0; p < nparts; ++p) {
      if (parts[p].data) {
        std::memcpy(parts[p].data + static_cast<size_t>(b) * parts[p].cols, g,
                    sizeof(float) * parts[p].cols);
      }
      g += parts[p].cols;
    }
  }
}

double mse_loss(float* dpred, const float* pred, const float* target, size_t n, float scale) {
  double s = 0.0;
  const float k = 2.0f * scale / static_cast<float>(n);
  for (size_t i = 0; i < n; ++i) {
    const float e = pred[i] - target[i];
    s += static_cast<double>(e) * e;
    if (dpred) dpred[i] += k * e;
  }
  return s / static_cast<double>(n);
}

double normalized_mse_loss(float* dpred, const float* pred, const float* target, int rows,
                           int cols, float scale) {
  double s = 0.0;
  const size_t n = static_cast<size_t>(rows) * cols;
  // d loss / d u = 2 (u - v) / n; through u = p / |p| that is (g - u (u . g)) / |p|, and g / eps
  // where the norm is clamped (the clamp has no gradient).
  const float k = 2.0f * scale / static_cast<float>(n);
  std::vector<float> u(static_cast<size_t>(cols)), g(static_cast<size_t>(cols));
  for (int r = 0; r < rows; ++r) {
    const float* p = pred + static_cast<size_t>(r) * cols;
    const float* t = target + static_cast<size_t>(r) * cols;
    double pp = 0.0, tt = 0.0;
    for (int j = 0; j < cols; ++j) {
      pp += static_cast<double>(p[j]) * p[j];
      tt += static_cast<double>(t[j]) * t[j];
    }
    const float pn = static_cast<float>(std::sqrt(pp)), tn = static_cast<float>(std::sqrt(tt));
    const bool clamped = pn < kNormalizeEps;
    const float pd = std::max(pn, kNormalizeEps), td = std::max(tn, kNormalizeEps);
    double ug = 0.0;
    for (int j = 0; j < cols; ++j) {
      u[j] = p[j] / pd;
      const float e = u[j] - t[j] / td;
      s += static_cast<double>(e) * e;
      g[j] = k * e;
      ug += static_cast<double>(u[j]) * g[j];
    }
    if (!dpred) continue;
    float* d = dpred + static_cast<size_t>(r) * cols;
    const float proj = clamped ? 0.0f : static_cast<float>(ug);
    for (int j = 0; j < cols; ++j) d[j] += (g[j] - u[j] * proj) / pd;
  }
  return n > 0 ? s / static_cast<double>(n) : 0.0;
}

void min_forward(float* out, const float* a, const float* b, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = a[i] <= b[i] ? a[i] : b[i];
}

void min_backward(float* da, float* db, const float* dout, const float* a, const float* b,
                  size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (a[i] <= b[i]) {
      if (da) da[i] += dout[i];
    } else if (db) {
      db[i] += dout[i];
    }
  }
}

}  // namespace hands::kernels
