// AVX-512-BF16 kernels, compiled with -mavx512bf16 on top of the AVX-512 flags. The table's fp32
// entries are the AVX-512 ones (fill_avx512_table), so fp32 results equal the avx512 table's bit
// for bit; its bf16 entries round operands to bf16 (VCVTNEPS2BF16: round to nearest even, inputs
// below 2^-126 flushed to zero) and multiply pairs with VDPBF16PS (fp32 accumulation). The
// operand formats are the ones isa_table.hpp states for every ISA with bf16.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

#include "learn/kernels/avx512_traits.hpp"

namespace hands::kernels {
namespace {

using M16 = __mmask16;

inline M16 mask16(int n) { return Avx512::mask(n); }

// ---- conversions ------------------------------------------------------------------------------

// 16 floats -> 16 bf16 (round to nearest even).
inline __m256i cvt16(__m512 v) { return (__m256i)_mm512_cvtneps_pbh(v); }

// 16 pairs (lo[i], hi[i]) from two vectors of 16 floats.
inline __m512i pairs16(__m512 lo, __m512 hi) {
  const __m512i l = _mm512_maskz_cvtepu16_epi32(0xFFFF, cvt16(lo));
  const __m512i h = _mm512_maskz_cvtepu16_epi32(0xFFFF, cvt16(hi));
  return _mm512_or_si512(l, _mm512_maskz_slli_epi32(0xFFFF, h, 16));
}

// 16 uint8 -> x / 255 - 0.5 as u8_to_centered computes it. The quotient is x * (1/255) refined
// by one FMA residual step, which equals the IEEE division x / 255 for every x in 0..255 (checked
// exhaustively by test_bf16.cpp's U8ConversionEqualsFp32Path) at a fraction of a divide's cost.
inline __m512 centered16(const uint8_t* p, M16 m) {
  const __m128i b = _mm_maskz_loadu_epi8(m, p);
  const __m512 f = _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepu8_epi32(0xFFFF, b));
  const __m512 r = _mm512_set1_ps(1.0f / 255.0f);
  const __m512 q0 = _mm512_mul_ps(f, r);
  const __m512 rem = _mm512_fnmadd_ps(q0, _mm512_set1_ps(255.0f), f);
  return _mm512_sub_ps(_mm512_fmadd_ps(rem, r, q0), _mm512_set1_ps(0.5f));
}

void to_bf16_avx512bf16(uint16_t* dst, const float* src, size_t n) {
  size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + i), cvt16(_mm512_loadu_ps(src + i)));
  }
  if (i < n) {
    const M16 m = mask16(static_cast<int>(n - i));
    _mm256_mask_storeu_epi16(dst + i, m, cvt16(_mm512_maskz_loadu_ps(m, src + i)));
  }
}

void u8_to_bf16_avx512bf16(uint16_t* dst, const uint8_t* src, size_t n) {
  for (size_t i = 0; i < n; i += 16) {
    const M16 m = mask16(static_cast<int>(n - i < 16 ? n - i : 16));
    _mm256_mask_storeu_epi16(dst + i, m, cvt16(centered16(src + i, m)));
  }
}

void pack_pairs_avx512bf16(uint32_t* dst, const float* lo, const float* hi, size_t n) {
  for (size_t i = 0; i < n; i += 16) {
    const M16 m = mask16(static_cast<int>(n - i < 16 ? n - i : 16));
    const __m512 h = hi ? _mm512_maskz_loadu_ps(m, hi + i) : _mm512_setzero_ps();
    _mm512_mask_storeu_epi32(dst + i, m, pairs16(_mm512_maskz_loadu_ps(m, lo + i), h));
  }
}

void pack_pairs_u8_avx512bf16(uint32_t* dst, const uint8_t* lo, const uint8_t* hi, size_t n) {
  for (size_t i = 0; i < n; i += 16) {
    const M16 m = mask16(static_cast<int>(n - i < 16 ? n - i : 16));
    const __m512 h = hi ? centered16(hi + i, m) : _mm512_setzero_ps();
    _mm512_mask_storeu_epi32(dst + i, m, pairs16(centered16(lo + i, m), h));
  }
}

// The pair at p (two bf16, maybe 2-byte aligned only) broadcast to 16 lanes.
inline __m512bh bcast_pair(const uint16_t* p) {
  uint32_t v;
  __builtin_memcpy(&v, p, 4);
  return (__m512bh)_mm512_set1_epi32(static_cast<int>(v));
}
inline __m512bh bcast_pair(const uint32_t* p) { return (__m512bh)_mm512_set1_epi32(static_cast<int>(*p)); }
inline __m512bh ld_pairs(const void* p, M16 m) { return (__m512bh)_mm512_maskz_loadu_epi32(m, p); }
inline __m512 dp(__m512 acc, __m512bh a, __m512bh b) { return _mm512_dpbf16_ps(acc, a, b); }

// ---- conv3x3 forward: P output pixels x 32 output channels ------------------------------------

// x: bf16 input at (row oy * S, pixel ox0 * S); CIN / S compile-time when non-zero. Out: float,
// or uint16_t (the fp32 result rounded to bf16 in the epilogue, as to_bf16 rounds it).
template <int P, int CIN, int S, class Out>
inline void conv_fwd_tile(Out* out, const uint16_t* x, const uint32_t* wp, const float* bias,
                          const Conv3x3Dims& d, int kp, int coutp, int oc0, M16 m0, M16 m1,
                          bool relu) {
  const int cin = CIN ? CIN : d.cin;
  const size_t xs = static_cast<size_t>(S ? S : d.stride) * cin;
  const size_t rs = static_cast<size_t>(d.iw) * cin;
  const int pairs = (3 * cin + 1) / 2;
  const size_t cout = d.cout;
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
    const uint32_t* wk = wp + static_cast<size_t>(ky) * kp * coutp + oc0;
    for (int t = 0; t < pairs; ++t) {
      const __m512bh w0 = ld_pairs(wk, m0);
      const __m512bh w1 = ld_pairs(wk + 16, m1);
#pragma GCC unroll 16
      for (int p = 0; p < P; ++p) {
        const __m512bh xv = bcast_pair(xr + p * xs + 2 * t);
        acc0[p] = dp(acc0[p], xv, w0);
        acc1[p] = dp(acc1[p], xv, w1);
      }
      wk += coutp;
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    __m512 r0 = acc0[p], r1 = acc1[p];
    if (relu) {
      r0 = Avx512::max(r0, _mm512_setzero_ps());
      r1 = Avx512::max(r1, _mm512_setzero_ps());
    }
    if constexpr (sizeof(Out) == 2) {
      _mm256_mask_storeu_epi16(out + p * cout + oc0, m0, cvt16(r0));
      _mm256_mask_storeu_epi16(out + p * cout + oc0 + 16, m1, cvt16(r1));
    } else {
      _mm512_mask_storeu_ps(out + p * cout + oc0, m0, r0);
      _mm512_mask_storeu_ps(out + p * cout + oc0 + 16, m1, r1);
    }
  }
}

template <int P, int CIN, int S, class Out>
inline void conv_fwd_pick(int p, Out* out, const uint16_t* x, const uint32_t* wp,
                          const float* bias, const Conv3x3Dims& d, int kp, int coutp, int oc0,
                          M16 m0, M16 m1, bool relu) {
  if (p == P) {
    conv_fwd_tile<P, CIN, S, Out>(out, x, wp, bias, d, kp, coutp, oc0, m0, m1, relu);
  } else if constexpr (P > 1) {
    conv_fwd_pick<P - 1, CIN, S, Out>(p, out, x, wp, bias, d, kp, coutp, oc0, m0, m1, relu);
  }
}

template <int CIN, int S, class Out>
void conv_fwd_rows(Out* out, const uint16_t* in, const uint32_t* wp, const float* bias,
                   const Conv3x3Dims& d, int rows, bool relu) {
  constexpr int PMAX = Avx512::kConvP;  // 12 pixels x 2 vectors = 24 accumulators
  const int kp = ((3 * d.cin + 1) / 2 + 15) / 16 * 16, coutp = (d.cout + 15) / 16 * 16;
  const size_t row = static_cast<size_t>(d.iw) * d.cin;
  const int nb = (d.ow + PMAX - 1) / PMAX;  // balanced pixel blocks along W
  for (int oy = 0; oy < rows; ++oy) {
    Out* orow = out + static_cast<size_t>(oy) * d.ow * d.cout;
    const uint16_t* xrow = in + static_cast<size_t>(oy) * d.stride * row;
    for (int blk = 0; blk < nb; ++blk) {
      const int ox0 = blk * d.ow / nb, ox1 = (blk + 1) * d.ow / nb;
      for (int oc0 = 0; oc0 < d.cout; oc0 += 32) {
        conv_fwd_pick<PMAX, CIN, S, Out>(ox1 - ox0, orow + static_cast<size_t>(ox0) * d.cout,
                                    xrow + static_cast<size_t>(ox0) * d.stride * d.cin, wp, bias,
                                    d, kp, coutp, oc0, mask16(d.cout - oc0),
                                    mask16(d.cout - oc0 - 16), relu);
      }
    }
  }
}

template <class Out>
void conv_fwd_any(Out* out, const uint16_t* in, const uint32_t* wp, const float* bias,
                  const Conv3x3Dims& d, int rows, bool relu) {
  if (d.cin == 32 && d.stride == 1) {
    conv_fwd_rows<32, 1>(out, in, wp, bias, d, rows, relu);
  } else if (d.cin == 9 && d.stride == 2) {
    conv_fwd_rows<9, 2>(out, in, wp, bias, d, rows, relu);
  } else {
    conv_fwd_rows<0, 0>(out, in, wp, bias, d, rows, relu);
  }
}

void conv3x3_fwd_bf16_avx512bf16(float* out, const uint16_t* in, const uint32_t* wp,
                                 const float* bias, const Conv3x3Dims& d, int rows, bool relu) {
  conv_fwd_any(out, in, wp, bias, d, rows, relu);
}

void conv3x3_fwd_bf16_out_avx512bf16(uint16_t* out, const uint16_t* in, const uint32_t* wp,
                                     const float* bias, const Conv3x3Dims& d, int rows,
                                     bool relu) {
  conv_fwd_any(out, in, wp, bias, d, rows, relu);
}

// ---- conv3x3 weight gradient over a sample pair: C input positions x 32 output channels ---------

// dw: row (ky, j0) of the (3, 3 Cin, Cout) view + oc0; in: pairs at pixel (ky, 0) + j0;
// g: dout pairs + oc0.
template <int C>
inline void conv_wgrad_tile(float* dw, const uint32_t* in, const uint32_t* g,
                            const Conv3x3Dims& d, M16 m0, M16 m1) {
  const size_t cout = d.cout;
  const size_t xs = static_cast<size_t>(d.stride) * d.cin;
  const size_t rs = static_cast<size_t>(d.stride) * d.iw * d.cin;
  __m512 a0[C], a1[C];
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    a0[c] = _mm512_maskz_loadu_ps(m0, dw + c * cout);
    a1[c] = _mm512_maskz_loadu_ps(m1, dw + c * cout + 16);
  }
  for (int oy = 0; oy < d.oh; ++oy) {
    const uint32_t* x = in + oy * rs;
    const uint32_t* gr = g + static_cast<size_t>(oy) * d.ow * cout;
    for (int ox = 0; ox < d.ow; ++ox) {
      const __m512bh g0 = ld_pairs(gr, m0);
      const __m512bh g1 = ld_pairs(gr + 16, m1);
#pragma GCC unroll 16
      for (int c = 0; c < C; ++c) {
        const __m512bh xv = bcast_pair(x + c);
        a0[c] = dp(a0[c], xv, g0);
        a1[c] = dp(a1[c], xv, g1);
      }
      x += xs;
      gr += cout;
    }
  }
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    _mm512_mask_storeu_ps(dw + c * cout, m0, a0[c]);
    _mm512_mask_storeu_ps(dw + c * cout + 16, m1, a1[c]);
  }
}

template <int C>
inline void conv_wgrad_pick(int c, float* dw, const uint32_t* in, const uint32_t* g,
                            const Conv3x3Dims& d, M16 m0, M16 m1) {
  if (c == C) {
    conv_wgrad_tile<C>(dw, in, g, d, m0, m1);
  } else if constexpr (C > 1) {
    conv_wgrad_pick<C - 1>(c, dw, in, g, d, m0, m1);
  }
}

void conv3x3_wgrad_bf16_avx512bf16(float* dw, const uint32_t* in, const uint32_t* dout,
                                   const Conv3x3Dims& d, uint32_t* /*scratch*/) {
  constexpr int CMAX = Avx512::kWgradC;  // 14 positions x 2 vectors = 28 accumulators
  const int run = 3 * d.cin;
  const int nb = (run + CMAX - 1) / CMAX;
  for (int ky = 0; ky < 3; ++ky) {
    const uint32_t* xk = in + static_cast<size_t>(ky) * d.iw * d.cin;
    for (int blk = 0; blk < nb; ++blk) {
      const int c0 = blk * run / nb, c1 = (blk + 1) * run / nb;
      for (int oc0 = 0; oc0 < d.cout; oc0 += 32) {
        conv_wgrad_pick<CMAX>(c1 - c0, dw + (static_cast<size_t>(ky) * run + c0) * d.cout + oc0,
                              xk + c0, dout + oc0, d, mask16(d.cout - oc0),
                              mask16(d.cout - oc0 - 16));
      }
    }
  }
}

// ---- Linear forward: R rows x N outputs as dot products over k (32 bf16 per step) --------------

template <int R, int N>
inline void lin_fwd_tile(float* y, int n, const uint16_t* x, int ldx, const uint16_t* w, int ldw,
                         int k) {
  __m512 acc[R][N];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) acc[r][j] = _mm512_setzero_ps();
  }
  for (int i = 0; i < k; i += 32) {
    __m512bh xv[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) xv[r] = (__m512bh)_mm512_loadu_si512(x + static_cast<size_t>(r) * ldx + i);
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) {
      const __m512bh wv = (__m512bh)_mm512_loadu_si512(w + static_cast<size_t>(j) * ldw + i);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) acc[r][j] = dp(acc[r][j], xv[r], wv);
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) y[static_cast<size_t>(r) * n + j] += Avx512::hsum(acc[r][j]);
  }
}

template <int R, int N>
inline void lin_fwd_pick(int r, int nn, float* y, int n, const uint16_t* x, int ldx,
                         const uint16_t* w, int ldw, int k) {
  if (r == R) {
    if (nn == N) {
      lin_fwd_tile<R, N>(y, n, x, ldx, w, ldw, k);
    } else if constexpr (N > 1) {
      lin_fwd_pick<R, N - 1>(r, nn, y, n, x, ldx, w, ldw, k);
    }
  } else if constexpr (R > 1) {
    lin_fwd_pick<R - 1, N>(r, nn, y, n, x, ldx, w, ldw, k);
  }
}

void linear_fwd_bf16_avx512bf16(float* y, const uint16_t* x, int ldx, const uint16_t* w, int ldw,
                                int rows, int k, int n) {
  constexpr int R = 4, N = 6;  // 24 accumulators, 4 + 1 operand registers
  for (int r0 = 0; r0 < rows; r0 += R) {
    const int rr = rows - r0 < R ? rows - r0 : R;
    for (int j0 = 0; j0 < n; j0 += N) {
      const int nn = n - j0 < N ? n - j0 : N;
      lin_fwd_pick<R, N>(rr, nn, y + static_cast<size_t>(r0) * n + j0, n,
                         x + static_cast<size_t>(r0) * ldx, ldx, w + static_cast<size_t>(j0) * ldw,
                         ldw, k);
    }
  }
}

// ---- Linear backward: outer products of broadcast pairs with 6 vectors of 16 columns -----------

constexpr int kKv = 6;

// out (R rows, stride ldo) = [out +] a (R rows of bf16 pairs, stride lda) . b (len / 2 rows of
// packed pairs, stride ldb), `cols` (<= 16 kKv) valid columns: the one tile both Linear
// backwards use (dx = dy . w overwrites, dw += dy^T . x accumulates).
template <int R, bool kAccumulate>
inline void pair_tile(float* out, int ldo, const uint16_t* a, int lda, const uint32_t* b, int ldb,
                      int len, int cols) {
  M16 mk[kKv];
#pragma GCC unroll 8
  for (int v = 0; v < kKv; ++v) mk[v] = mask16(cols - 16 * v);
  __m512 acc[R][kKv];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int v = 0; v < kKv; ++v) {
      acc[r][v] = kAccumulate ? _mm512_maskz_loadu_ps(mk[v], out + static_cast<size_t>(r) * ldo + 16 * v)
                              : _mm512_setzero_ps();
    }
  }
  for (int t = 0; t < len / 2; ++t) {
    __m512bh bv[kKv];
#pragma GCC unroll 8
    for (int v = 0; v < kKv; ++v) bv[v] = ld_pairs(b + static_cast<size_t>(t) * ldb + 16 * v, mk[v]);
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      const __m512bh g = bcast_pair(a + static_cast<size_t>(r) * lda + 2 * t);
#pragma GCC unroll 8
      for (int v = 0; v < kKv; ++v) acc[r][v] = dp(acc[r][v], g, bv[v]);
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int v = 0; v < kKv; ++v) _mm512_mask_storeu_ps(out + static_cast<size_t>(r) * ldo + 16 * v, mk[v], acc[r][v]);
  }
}

// pair_tile for a run-time row count r <= R.
template <int R, bool kAccumulate>
inline void pair_tile_pick(int r, float* out, int ldo, const uint16_t* a, int lda, const uint32_t* b,
                           int ldb, int len, int cols) {
  if (r == R) {
    pair_tile<R, kAccumulate>(out, ldo, a, lda, b, ldb, len, cols);
  } else if constexpr (R > 1) {
    pair_tile_pick<R - 1, kAccumulate>(r, out, ldo, a, lda, b, ldb, len, cols);
  }
}

void linear_bwd_input_bf16_avx512bf16(float* dx, const uint16_t* dy, int ldy, const uint32_t* wp,
                                      int ldw, int rows, int k, int n) {
  constexpr int R = 4, KW = kKv * 16;
  for (int i0 = 0; i0 < k; i0 += KW) {
    const int cols = k - i0 < KW ? k - i0 : KW;
    for (int r0 = 0; r0 < rows; r0 += R) {
      const int rr = rows - r0 < R ? rows - r0 : R;
      pair_tile_pick<R, false>(rr, dx + static_cast<size_t>(r0) * k + i0, k,
                               dy + static_cast<size_t>(r0) * ldy, ldy, wp + i0, ldw, n, cols);
    }
  }
}

void linear_bwd_weight_bf16_avx512bf16(float* dw, int ldw, const uint16_t* dyt, int ldt,
                                       const uint32_t* xp, int ldx, int rows, int n, int cols) {
  constexpr int J = 4, KW = kKv * 16;
  for (int c0 = 0; c0 < cols; c0 += KW) {
    const int cc = cols - c0 < KW ? cols - c0 : KW;
    for (int j0 = 0; j0 < n; j0 += J) {
      const int jj = n - j0 < J ? n - j0 : J;
      pair_tile_pick<J, true>(jj, dw + static_cast<size_t>(j0) * ldw + c0, ldw,
                              dyt + static_cast<size_t>(j0) * ldt, ldt, xp + c0, ldx, rows, cc);
    }
  }
}

// ---- fp32 column sums ------------------------------------------------------------------------

void sum_rows_avx512bf16(float* acc, const float* x, size_t rows, int cols) {
  for (int c0 = 0; c0 < cols; c0 += 64) {
    M16 m[4];
    __m512 a[4];
#pragma GCC unroll 4
    for (int v = 0; v < 4; ++v) {
      m[v] = mask16(cols - c0 - 16 * v);
      a[v] = _mm512_maskz_loadu_ps(m[v], acc + c0 + 16 * v);
    }
    for (size_t r = 0; r < rows; ++r) {
      const float* xr = x + r * cols + c0;
#pragma GCC unroll 4
      for (int v = 0; v < 4; ++v) a[v] = _mm512_add_ps(a[v], _mm512_maskz_loadu_ps(m[v], xr + 16 * v));
    }
#pragma GCC unroll 4
    for (int v = 0; v < 4; ++v) _mm512_mask_storeu_ps(acc + c0 + 16 * v, m[v], a[v]);
  }
}

// ---- peak -----------------------------------------------------------------------------------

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
  fill_avx512_table(t);  // the fp32 entries, bit for bit
  t.isa = Isa::avx512bf16;
  t.name = "avx512bf16";
  t.to_bf16 = to_bf16_avx512bf16;
  t.u8_to_bf16 = u8_to_bf16_avx512bf16;
  t.pack_pairs = pack_pairs_avx512bf16;
  t.pack_pairs_u8 = pack_pairs_u8_avx512bf16;
  t.conv3x3_fwd_bf16 = conv3x3_fwd_bf16_avx512bf16;
  t.conv3x3_fwd_bf16_out = conv3x3_fwd_bf16_out_avx512bf16;
  t.conv3x3_wgrad_bf16 = conv3x3_wgrad_bf16_avx512bf16;
  t.linear_fwd_bf16 = linear_fwd_bf16_avx512bf16;
  t.linear_bwd_input_bf16 = linear_bwd_input_bf16_avx512bf16;
  t.linear_bwd_weight_bf16 = linear_bwd_weight_bf16_avx512bf16;
  t.sum_rows = sum_rows_avx512bf16;
  t.bf16_peak = dpbf16_peak_avx512_24chains;
  fill_winograd_avx512bf16(t);
}

}  // namespace hands::kernels
