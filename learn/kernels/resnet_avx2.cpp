// AVX2 + FMA instantiation of the ResNet microkernels (compiled with -mavx2 -mfma).
#include <immintrin.h>

#include "learn/kernels/resnet_table.hpp"

namespace hands::kernels {
namespace {

// The operations resnet_impl.hpp needs on 8 float lanes (the same semantics as avx2.cpp's
// traits, which live inside that translation unit).
struct Avx2R {
  using V = __m256;
  using M = __m256i;
  static constexpr int L = 8;
  static V zero() { return _mm256_setzero_ps(); }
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
  static V bcast(const float* p) { return _mm256_broadcast_ss(p); }
  static V fma(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static M mask(int n) {
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  }
};

}  // namespace
}  // namespace hands::kernels

#include "learn/kernels/resnet_impl.hpp"

namespace hands::kernels {

void fill_res_avx2(ResTable& t) { fill_res_simd<Avx2R>(t, Isa::avx2); }

}  // namespace hands::kernels
