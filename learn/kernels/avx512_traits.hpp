// AVX-512F vector traits for simd_impl.hpp. Included only by translation units compiled with
// AVX-512 flags (avx512.cpp, avx512bf16.cpp); everything is in an anonymous namespace.
#pragma once
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

namespace hands::kernels {
namespace {

// 16 float lanes; 32 zmm registers allow 24 accumulators in the conv tiles.
struct Avx512 {
  using V = __m512;
  using M = __mmask16;
  static constexpr int L = 16;
  static constexpr int kConvP = 12;   // conv forward: 12 pixels x 32 channels = 24 accumulators
  static constexpr int kWgradC = 14;  // weight grad: 14 input channels x 32 output channels
  static constexpr int kLinRows = 4, kLinCols = 6, kLinKv = 4;

  static V zero() { return _mm512_setzero_ps(); }
  static V set1(float x) { return _mm512_set1_ps(x); }
  template <bool Full>
  static V ld(const float* p, M m) {
    if constexpr (Full) {
      return _mm512_loadu_ps(p);
    } else {
      return _mm512_maskz_loadu_ps(m, p);
    }
  }
  template <bool Full>
  static void st(float* p, V v, M m) {
    if constexpr (Full) {
      _mm512_storeu_ps(p, v);
    } else {
      _mm512_mask_storeu_ps(p, m, v);
    }
  }
  // 16 uint8 -> 16 floats.
  static V u8_to_float(const uint8_t* p) {
    return _mm512_maskz_cvtepi32_ps(
        0xFFFF, _mm512_maskz_cvtepu8_epi32(0xFFFF, _mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
  }
  static V bcast(const float* p) { return _mm512_set1_ps(*p); }
  static V fma(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V div(V a, V b) { return _mm512_div_ps(a, b); }
  static V sqrt(V a) { return _mm512_maskz_sqrt_ps(0xFFFF, a); }
  // Zero-masked forms and no unmasked extracts: GCC 12's unmasked _mm512_max_ps, _sqrt_ps and
  // _extract* trip -Wmaybe-uninitialized inside the system header (GCC bug 105593).
  static V max(V a, V b) { return _mm512_maskz_max_ps(0xFFFF, a, b); }
  static M mask(int n) {
    return n <= 0 ? M{0} : n >= 16 ? M{0xFFFF} : static_cast<M>((1u << n) - 1u);
  }
  static float hsum(V v) {
    V s = _mm512_add_ps(v, _mm512_maskz_shuffle_f32x4(0xFFFF, v, v, _MM_SHUFFLE(1, 0, 3, 2)));
    s = _mm512_add_ps(s, _mm512_maskz_shuffle_f32x4(0xFFFF, s, s, _MM_SHUFFLE(2, 3, 0, 1)));
    s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, _MM_SHUFFLE(1, 0, 3, 2)));
    s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, _MM_SHUFFLE(2, 3, 0, 1)));
    return _mm512_cvtss_f32(s);
  }
};

}  // namespace
}  // namespace hands::kernels

