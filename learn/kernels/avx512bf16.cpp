// AVX-512-BF16 convolution (VDPBF16PS: bf16 pairs in, fp32 accumulate), compiled with
// -mavx512bf16 on top of the AVX-512 flags. Everything else in its table is the fp32 AVX-512
// code. Opt-in only (HANDS_KERNELS=avx512bf16): it changes the forward's and the input
// gradient's precision (inputs and weights rounded to bf16, 8-bit mantissa); weight gradients,
// Linear and Adam stay fp32.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

#include "learn/kernels/avx512_traits.hpp"
#include "learn/kernels/simd_impl.hpp"

namespace hands::kernels {
namespace {

// Scratch bounds (on the stack, per call): paired weights for Cin, Cout <= 64, and the input rows
// one call converts. Larger shapes fall back to the fp32 kernel.
constexpr int kMaxC = 64;
constexpr int kMaxPairs = 3 * ((3 * kMaxC + 1) / 2) * kMaxC;  // (3, T, Cout) 32-bit pairs
constexpr int kMaxX = 32768;                                   // bf16 input elements

// 16 floats -> bf16 bits (round to nearest even) in the low half of each 32-bit lane.
inline __m512i bf16_bits(__m512 v) {
  const __m512i u = _mm512_castps_si512(v);
  // The zero-masked shifts: GCC 12's unmasked forms trip -Wmaybe-uninitialized (bug 105593).
  const __m512i lsb =
      _mm512_and_si512(_mm512_maskz_srli_epi32(0xFFFF, u, 16), _mm512_set1_epi32(1));
  const __m512i rounded = _mm512_add_epi32(u, _mm512_add_epi32(_mm512_set1_epi32(0x7FFF), lsb));
  return _mm512_maskz_srli_epi32(0xFFFF, rounded, 16);
}

// dst (n) bf16 = src (n) float.
inline void to_bf16(uint16_t* dst, const float* src, size_t n) {
  for (size_t i = 0; i < n; i += 16) {
    const __mmask16 m = Avx512::mask(static_cast<int>(n - i < 16 ? n - i : 16));
    _mm512_mask_cvtepi32_storeu_epi16(dst + i, m, bf16_bits(_mm512_maskz_loadu_ps(m, src + i)));
  }
}

// wp (3, T, Cout) pairs (w[ky, 2t], w[ky, 2t + 1]) of the (3, 3 Cin, Cout) weight; a missing
// odd partner is zero.
inline void pair_weights(uint32_t* wp, const float* w, int cin, int cout) {
  const int run = 3 * cin, pairs = (run + 1) / 2;
  for (int ky = 0; ky < 3; ++ky) {
    for (int t = 0; t < pairs; ++t) {
      const float* lo = w + (static_cast<size_t>(ky) * run + 2 * t) * cout;
      const bool has_hi = 2 * t + 1 < run;
      for (int oc0 = 0; oc0 < cout; oc0 += 16) {
        const __mmask16 m = Avx512::mask(cout - oc0);
        const __m512i a = bf16_bits(_mm512_maskz_loadu_ps(m, lo + oc0));
        const __m512i b =
            has_hi ? bf16_bits(_mm512_maskz_loadu_ps(m, lo + cout + oc0)) : _mm512_setzero_si512();
        _mm512_mask_storeu_epi32(wp + (static_cast<size_t>(ky) * pairs + t) * cout + oc0, m,
                                 _mm512_or_si512(a, _mm512_maskz_slli_epi32(0xFFFF, b, 16)));
      }
    }
  }
}

inline __m512bh pair_at(const uint16_t* p) {
  uint32_t v;
  __builtin_memcpy(&v, p, 4);
  return (__m512bh)_mm512_set1_epi32(static_cast<int>(v));
}

// P output pixels x 32 output channels. x: bf16 input at (row of oy * S, pixel ox0 * S).
template <int P>
inline void conv3x3_fwd_bf16_tile(float* out, const uint16_t* x, const uint32_t* wp,
                                  const float* bias, int pairs, size_t xs, size_t rs, int cout,
                                  int oc0, __mmask16 m0, __mmask16 m1, bool relu) {
  __m512 acc0[P], acc1[P];
  const __m512 b0 = bias ? _mm512_maskz_loadu_ps(m0, bias + oc0) : _mm512_setzero_ps();
  const __m512 b1 = bias ? _mm512_maskz_loadu_ps(m1, bias + oc0 + 16) : _mm512_setzero_ps();
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    acc0[p] = b0;
    acc1[p] = b1;
  }
  for (int ky = 0; ky < 3; ++ky) {
    const uint16_t* xr = x + ky * rs;
    const uint32_t* wk = wp + static_cast<size_t>(ky) * pairs * cout + oc0;
    for (int t = 0; t < pairs; ++t) {
      const __m512bh w0 = (__m512bh)_mm512_maskz_loadu_epi32(m0, wk);
      const __m512bh w1 = (__m512bh)_mm512_maskz_loadu_epi32(m1, wk + 16);
#pragma GCC unroll 16
      for (int p = 0; p < P; ++p) {
        const __m512bh xv = pair_at(xr + p * xs + 2 * t);
        acc0[p] = _mm512_dpbf16_ps(acc0[p], xv, w0);
        acc1[p] = _mm512_dpbf16_ps(acc1[p], xv, w1);
      }
      wk += cout;
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    __m512 r0 = acc0[p], r1 = acc1[p];
    if (relu) {
      r0 = Avx512::max(r0, _mm512_setzero_ps());
      r1 = Avx512::max(r1, _mm512_setzero_ps());
    }
    _mm512_mask_storeu_ps(out + p * cout + oc0, m0, r0);
    _mm512_mask_storeu_ps(out + p * cout + oc0 + 16, m1, r1);
  }
}

template <int P>
inline void conv3x3_fwd_bf16_pick(int p, float* out, const uint16_t* x, const uint32_t* wp,
                                  const float* bias, int pairs, size_t xs, size_t rs, int cout,
                                  int oc0, __mmask16 m0, __mmask16 m1, bool relu) {
  if (p == P) {
    conv3x3_fwd_bf16_tile<P>(out, x, wp, bias, pairs, xs, rs, cout, oc0, m0, m1, relu);
  } else if constexpr (P > 1) {
    conv3x3_fwd_bf16_pick<P - 1>(p, out, x, wp, bias, pairs, xs, rs, cout, oc0, m0, m1, relu);
  }
}

void conv3x3_fwd_bf16_avx512_oc32(float* out, const float* in, const float* w, const float* bias,
                                  const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  const size_t row = static_cast<size_t>(d.iw) * d.cin;
  const int rows_per_group = static_cast<int>((kMaxX - 2) / row) - 3;  // input rows beyond 3
  if (d.cin > kMaxC || d.cout > kMaxC || rows_per_group < 1) {
    conv3x3_fwd_impl<Avx512>(out, in, w, bias, d, oy0, oy1, relu);
    return;
  }
  alignas(64) uint32_t wp[kMaxPairs];
  alignas(64) uint16_t xb[kMaxX];
  pair_weights(wp, w, d.cin, d.cout);
  const int pairs = (3 * d.cin + 1) / 2;
  const int group = rows_per_group / d.stride > 0 ? rows_per_group / d.stride : 1;
  constexpr int PMAX = Avx512::kConvP;
  const int nb = (d.ow + PMAX - 1) / PMAX;
  for (int g0 = oy0; g0 < oy1; g0 += group) {
    const int g1 = g0 + group < oy1 ? g0 + group : oy1;
    // Convert the input rows this group reads; two zeros after them absorb the overreach of an
    // odd (kx, ci) run's last pair (its weight partner is zero).
    const int iy0 = g0 * d.stride, iy1 = (g1 - 1) * d.stride + 3;
    const size_t n = static_cast<size_t>(iy1 - iy0) * row;
    to_bf16(xb, in + iy0 * row, n);
    xb[n] = 0;
    xb[n + 1] = 0;
    for (int oy = g0; oy < g1; ++oy) {
      float* orow = out + static_cast<size_t>(oy) * d.ow * d.cout;
      const uint16_t* xrow = xb + static_cast<size_t>(oy * d.stride - iy0) * row;
      for (int blk = 0; blk < nb; ++blk) {
        const int ox0 = blk * d.ow / nb, ox1 = (blk + 1) * d.ow / nb;
        for (int oc0 = 0; oc0 < d.cout; oc0 += 32) {
          conv3x3_fwd_bf16_pick<PMAX>(ox1 - ox0, orow + static_cast<size_t>(ox0) * d.cout,
                                      xrow + static_cast<size_t>(ox0) * d.stride * d.cin, wp,
                                      bias, pairs, static_cast<size_t>(d.stride) * d.cin, row,
                                      d.cout, oc0, Avx512::mask(d.cout - oc0),
                                      Avx512::mask(d.cout - oc0 - 16), relu);
        }
      }
    }
  }
}

void conv3x3_wgrad_f32_avx512bf16_oc32(float* dw, float* db, const float* in, const float* dout,
                                       const Conv3x3Dims& d) {
  conv3x3_wgrad_impl<Avx512>(dw, db, in, dout, d);
}
void adam_f32_avx512bf16(float* p, float* m, float* v, const float* g, size_t n,
                         const AdamStep& s) {
  adam_impl<Avx512>(p, m, v, g, n, s);
}
void linear_fwd_f32_avx512bf16(float* y, const float* x, const float* w, const float* b, int rows,
                               int k, int n) {
  linear_fwd_impl<Avx512>(y, x, w, b, rows, k, n);
}
void linear_bwd_input_f32_avx512bf16(float* dx, const float* dy, const float* w, int rows, int k,
                                     int n) {
  linear_bwd_input_impl<Avx512>(dx, dy, w, rows, k, n);
}
void linear_bwd_weight_f32_avx512bf16(float* dw, const float* dy, const float* x, int rows, int k,
                                      int n, int col0, int cols) {
  linear_bwd_weight_impl<Avx512>(dw, dy, x, rows, k, n, col0, cols);
}
void u8_to_centered_avx512bf16(float* out, const uint8_t* in, size_t n) {
  u8_to_centered_impl<Avx512>(out, in, n);
}

// The bf16 dot-product peak: 24 independent VDPBF16PS chains (64 flops each).
double dpbf16_peak_avx512_24chains(int64_t iters) {
  __m512 acc[24];
#pragma GCC unroll 32
  for (int c = 0; c < 24; ++c) acc[c] = _mm512_set1_ps(static_cast<float>(c));
  const __m512bh a = (__m512bh)_mm512_set1_epi32(0x3F803F80);  // (1.0, 1.0)
  const __m512bh b = (__m512bh)_mm512_set1_epi32(0x33D633D6);  // (~1e-7, ~1e-7)
  for (int64_t i = 0; i < iters; ++i) {
#pragma GCC unroll 32
    for (int c = 0; c < 24; ++c) acc[c] = _mm512_dpbf16_ps(acc[c], a, b);
  }
  __m512 s = acc[0];
#pragma GCC unroll 32
  for (int c = 1; c < 24; ++c) s = _mm512_add_ps(s, acc[c]);
  volatile float sink = Avx512::hsum(s);
  (void)sink;
  return 64.0 * 24.0 * static_cast<double>(iters);
}

}  // namespace

void fill_avx512bf16_table(Table& t) {
  t.isa = Isa::avx512bf16;
  t.name = "avx512bf16";
  t.conv3x3_fwd = conv3x3_fwd_bf16_avx512_oc32;
  t.conv3x3_wgrad = conv3x3_wgrad_f32_avx512bf16_oc32;
  t.adam = adam_f32_avx512bf16;
  t.linear_fwd = linear_fwd_f32_avx512bf16;
  t.linear_bwd_input = linear_bwd_input_f32_avx512bf16;
  t.linear_bwd_weight = linear_bwd_weight_f32_avx512bf16;
  t.u8_to_centered = u8_to_centered_avx512bf16;
  t.fma_peak = dpbf16_peak_avx512_24chains;
}

}  // namespace hands::kernels
