// AVX2 + FMA microkernels (compiled with -mavx2 -mfma; see learn/CMakeLists.txt).
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {
namespace {

// 8 float lanes; 16 ymm registers allow 12 accumulators in the conv tiles.
struct Avx2 {
  using V = __m256;
  using M = __m256i;
  static constexpr int L = 8;
  static constexpr int kConvP = 6;   // conv forward: 6 pixels x 16 channels = 12 accumulators
  static constexpr int kWgradC = 6;  // weight grad: 6 input channels x 16 output channels
  static constexpr int kLinRows = 2, kLinCols = 4, kLinKv = 4;

  static V zero() { return _mm256_setzero_ps(); }
  static V set1(float x) { return _mm256_set1_ps(x); }
  template <bool Full>
  static V ld(const float* p, M m) {
    if constexpr (Full) {
      return _mm256_loadu_ps(p);
    } else {
      return _mm256_maskload_ps(p, m);
    }
  }
  template <bool Full>
  static void st(float* p, V v, M m) {
    if constexpr (Full) {
      _mm256_storeu_ps(p, v);
    } else {
      _mm256_maskstore_ps(p, m, v);
    }
  }
  // 8 uint8 -> 8 floats.
  static V u8_to_float(const uint8_t* p) {
    return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
  }
  static V bcast(const float* p) { return _mm256_broadcast_ss(p); }
  static V fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V div(V a, V b) { return _mm256_div_ps(a, b); }
  static V sqrt(V a) { return _mm256_sqrt_ps(a); }
  static V max(V a, V b) { return _mm256_max_ps(a, b); }
  static M mask(int n) {
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  }
  static float hsum(V v) {
    const __m128 s4 = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    const __m128 s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    return _mm_cvtss_f32(_mm_add_ss(s2, _mm_movehdup_ps(s2)));
  }
};

}  // namespace
}  // namespace hands::kernels

#include "learn/kernels/simd_impl.hpp"
#include "learn/kernels/winograd_impl.hpp"

namespace hands::kernels {
namespace {

void conv3x3_fwd_f32_avx2_oc16(float* out, const float* in, const float* w, const float* bias,
                               const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  conv3x3_fwd_impl<Avx2>(out, in, w, bias, d, oy0, oy1, relu);
}
void conv3x3_wgrad_f32_avx2_oc16(float* dw, float* db, const float* in, const float* dout,
                                 const Conv3x3Dims& d) {
  conv3x3_wgrad_impl<Avx2>(dw, db, in, dout, d);
}
void adam_f32_avx2(float* p, float* m, float* v, const float* g, size_t n, const AdamStep& s) {
  adam_impl<Avx2>(p, m, v, g, n, s);
}
void linear_fwd_f32_avx2_2x4(float* y, const float* x, const float* w, const float* b, int rows,
                             int k, int n) {
  linear_fwd_impl<Avx2>(y, x, w, b, rows, k, n);
}
void linear_bwd_input_f32_avx2_2x32(float* dx, const float* dy, const float* w, int rows, int k,
                                    int n) {
  linear_bwd_input_impl<Avx2>(dx, dy, w, rows, k, n);
}
void linear_bwd_weight_f32_avx2_4x32(float* dw, const float* dy, const float* x, int rows, int k,
                                     int n, int col0, int cols) {
  linear_bwd_weight_impl<Avx2>(dw, dy, x, rows, k, n, col0, cols);
}
void u8_to_centered_avx2(float* out, const uint8_t* in, size_t n) {
  u8_to_centered_impl<Avx2>(out, in, n);
}
double fma_peak_avx2_12chains(int64_t iters) { return fma_peak_impl<Avx2, 12>(iters); }

void wino2_fwd_f32_avx2(float* out, const float* in, const float* u, const float* bias,
                      const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch) {
  wino_fwd_impl<Avx2, WinoF2<Avx2>>(out, in, u, bias, d, pad, ty0, ty1, relu, scratch);
}
void wino4_fwd_f32_avx2(float* out, const float* in, const float* u, const float* bias,
                      const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch) {
  wino_fwd_impl<Avx2, WinoF4<Avx2>>(out, in, u, bias, d, pad, ty0, ty1, relu, scratch);
}
void wino2_wgrad_f32_avx2(float* s, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d, float* scratch) {
  wino_wgrad_impl<Avx2, WinoF2<Avx2>>(s, db, in, dout, d, scratch);
}
void wino4_wgrad_f32_avx2(float* s, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d, float* scratch) {
  wino_wgrad_impl<Avx2, WinoF4<Avx2>>(s, db, in, dout, d, scratch);
}

}  // namespace

void fill_avx2_table(Table& t) {
  t.isa = Isa::avx2;
  t.name = "avx2";
  t.conv3x3_fwd = conv3x3_fwd_f32_avx2_oc16;
  t.conv3x3_wgrad = conv3x3_wgrad_f32_avx2_oc16;
  t.adam = adam_f32_avx2;
  t.linear_fwd = linear_fwd_f32_avx2_2x4;
  t.linear_bwd_input = linear_bwd_input_f32_avx2_2x32;
  t.linear_bwd_weight = linear_bwd_weight_f32_avx2_4x32;
  t.u8_to_centered = u8_to_centered_avx2;
  t.fma_peak = fma_peak_avx2_12chains;
  t.wino2_fwd = wino2_fwd_f32_avx2;
  t.wino4_fwd = wino4_fwd_f32_avx2;
  t.wino2_wgrad = wino2_wgrad_f32_avx2;
  t.wino4_wgrad = wino4_wgrad_f32_avx2;
}

}  // namespace hands::kernels
