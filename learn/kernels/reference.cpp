// Scalar reference microkernels: the definition every SIMD variant is tested against.
#include <cassert>
#include <cmath>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {
namespace {

void conv3x3_fwd_f32_ref(float* out, const float* in, const float* w, const float* bias,
                         const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  assert(oy0 >= 0 && oy1 <= d.oh);
  for (int oy = oy0; oy < oy1; ++oy) {
    for (int ox = 0; ox < d.ow; ++ox) {
      float* o = out + (static_cast<size_t>(oy) * d.ow + ox) * d.cout;
      for (int co = 0; co < d.cout; ++co) o[co] = bias ? bias[co] : 0.0f;
      for (int ky = 0; ky < 3; ++ky) {
        for (int kx = 0; kx < 3; ++kx) {
          const float* x =
              in + (static_cast<size_t>(oy * d.stride + ky) * d.iw + ox * d.stride + kx) * d.cin;
          const float* wk = w + static_cast<size_t>(ky * 3 + kx) * d.cin * d.cout;
          for (int ci = 0; ci < d.cin; ++ci) {
            for (int co = 0; co < d.cout; ++co) o[co] += x[ci] * wk[ci * d.cout + co];
          }
        }
      }
      if (relu) {
        for (int co = 0; co < d.cout; ++co) o[co] = o[co] > 0.0f ? o[co] : 0.0f;
      }
    }
  }
}

void conv3x3_wgrad_f32_ref(float* dw, float* db, const float* in, const float* dout,
                           const Conv3x3Dims& d) {
  for (int oy = 0; oy < d.oh; ++oy) {
    for (int ox = 0; ox < d.ow; ++ox) {
      const float* g = dout + (static_cast<size_t>(oy) * d.ow + ox) * d.cout;
      if (db) {
        for (int co = 0; co < d.cout; ++co) db[co] += g[co];
      }
      for (int ky = 0; ky < 3; ++ky) {
        for (int kx = 0; kx < 3; ++kx) {
          const float* x =
              in + (static_cast<size_t>(oy * d.stride + ky) * d.iw + ox * d.stride + kx) * d.cin;
          float* wk = dw + static_cast<size_t>(ky * 3 + kx) * d.cin * d.cout;
          for (int ci = 0; ci < d.cin; ++ci) {
            for (int co = 0; co < d.cout; ++co) wk[ci * d.cout + co] += x[ci] * g[co];
          }
        }
      }
    }
  }
}

void adam_f32_ref(float* p, float* m, float* v, const float* g, size_t n, const AdamStep& s) {
  for (size_t i = 0; i < n; ++i) {
    m[i] = s.beta1 * m[i] + s.one_minus_beta1 * g[i];
    v[i] = s.beta2 * v[i] + s.one_minus_beta2 * g[i] * g[i];
    const float denom = std::sqrt(v[i]) / s.bc2_sqrt + s.eps;
    p[i] -= s.step_size * m[i] / denom;
  }
}

void linear_fwd_f32_ref(float* y, const float* x, const float* w, const float* b, int rows, int k,
                        int n) {
  for (int r = 0; r < rows; ++r) {
    for (int j = 0; j < n; ++j) {
      float acc = 0.0f;
      for (int i = 0; i < k; ++i) acc += x[static_cast<size_t>(r) * k + i] * w[static_cast<size_t>(j) * k + i];
      y[static_cast<size_t>(r) * n + j] = acc + (b ? b[j] : 0.0f);
    }
  }
}

void linear_bwd_input_f32_ref(float* dx, const float* dy, const float* w, int rows, int k, int n) {
  for (int r = 0; r < rows; ++r) {
    float* o = dx + static_cast<size_t>(r) * k;
    for (int i = 0; i < k; ++i) o[i] = 0.0f;
    for (int j = 0; j < n; ++j) {
      const float g = dy[static_cast<size_t>(r) * n + j];
      const float* wj = w + static_cast<size_t>(j) * k;
      for (int i = 0; i < k; ++i) o[i] += g * wj[i];
    }
  }
}

void linear_bwd_weight_f32_ref(float* dw, const float* dy, const float* x, int rows, int k, int n,
                               int col0, int cols) {
  for (int j = 0; j < n; ++j) {
    float* o = dw + static_cast<size_t>(j) * k + col0;
    for (int r = 0; r < rows; ++r) {
      const float g = dy[static_cast<size_t>(r) * n + j];
      const float* xr = x + static_cast<size_t>(r) * k + col0;
      for (int i = 0; i < cols; ++i) o[i] += g * xr[i];
    }
  }
}

void u8_to_centered_ref(float* out, const uint8_t* in, size_t n) {
  for (size_t i = 0; i < n; ++i) out[i] = static_cast<float>(in[i]) / 255.0f - 0.5f;
}

// Scalar FMA chains: what the reference path can reach (the compiler may vectorise nothing).
double fma_peak_ref(int64_t iters) {
  float a[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  const float b = 0.999999f, c = 1e-7f;
  for (int64_t i = 0; i < iters; ++i) {
    for (float& x : a) x = x * b + c;
  }
  volatile float sink = a[0] + a[1] + a[2] + a[3] + a[4] + a[5] + a[6] + a[7];
  (void)sink;
  return 2.0 * 8.0 * static_cast<double>(iters);
}

}  // namespace

void fill_reference_table(Table& t) {
  t.isa = Isa::reference;
  t.name = "reference";
  t.conv3x3_fwd = conv3x3_fwd_f32_ref;
  t.conv3x3_wgrad = conv3x3_wgrad_f32_ref;
  t.adam = adam_f32_ref;
  t.linear_fwd = linear_fwd_f32_ref;
  t.linear_bwd_input = linear_bwd_input_f32_ref;
  t.linear_bwd_weight = linear_bwd_weight_f32_ref;
  t.u8_to_centered = u8_to_centered_ref;
  t.fma_peak = fma_peak_ref;
  fill_winograd_reference(t);
}

}  // namespace hands::kernels
