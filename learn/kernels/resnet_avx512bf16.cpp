// AVX-512-BF16 entries of the ResNet table (compiled with -mavx512bf16 on top of the AVX-512
// flags): the avx512 table's fp32 entries (bit for bit) plus the bf16 convolutions on VDPBF16PS.
// The register tiles are the fp32 ones (resnet_impl.hpp) with a pair of reduction elements per
// lane: 6 output pixels x 64 output channels (forward, input gradient) or 6 weight rows x 64
// channels (weight gradient), 24 zmm accumulators, the broadcast operand one uint32 pair.
//   forward          pairs along the window row's K Cin run (input and weight);
//   input gradient   pairs along Cout (dout and the transposed weight);
//   weight gradient  pairs of images: the pixel q of image 2i and of image 2i + 1 share the same
//                    window offset, so a pair array of two images is a plain channels-last
//                    image of uint32 and the tile is the fp32 one over half as many pixels.
#include <immintrin.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "learn/kernels/resnet_table.hpp"

#include "learn/kernels/avx512_traits.hpp"

namespace hands::kernels {
namespace {

using M16 = __mmask16;

constexpr int kNV = 4;  // vectors of 16 channels per tile
constexpr int kP = 6;   // pixels per forward / input-gradient tile
constexpr int kC = 6;   // weight rows per weight-gradient tile
constexpr int kCB = kNV * 16;

inline M16 mask16(int n) { return Avx512::mask(n); }

inline __m256i cvt16(__m512 v) { return (__m256i)_mm512_cvtneps_pbh(v); }

void to_bf16_rb(uint16_t* dst, const float* src, size_t n) {
  size_t i = 0;
  for (; i + 32 <= n; i += 32) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + i), cvt16(_mm512_loadu_ps(src + i)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + i + 16), cvt16(_mm512_loadu_ps(src + i + 16)));
  }
  for (; i < n; i += 16) {
    const M16 m = mask16(static_cast<int>(n - i < 16 ? n - i : 16));
    _mm256_mask_storeu_epi16(dst + i, m, cvt16(_mm512_maskz_loadu_ps(m, src + i)));
  }
}

void pack_pairs_rb(uint32_t* dst, const float* lo, const float* hi, size_t n) {
  for (size_t i = 0; i < n; i += 16) {
    const M16 m = mask16(static_cast<int>(n - i < 16 ? n - i : 16));
    const __m512 h = hi ? _mm512_maskz_loadu_ps(m, hi + i) : _mm512_setzero_ps();
    // The maskz forms: the plain ones trip -Wmaybe-uninitialized in GCC 12's headers.
    const __m512i lw = _mm512_maskz_cvtepu16_epi32(0xFFFF, cvt16(_mm512_maskz_loadu_ps(m, lo + i)));
    const __m512i hw = _mm512_maskz_cvtepu16_epi32(0xFFFF, cvt16(h));
    _mm512_mask_storeu_epi32(dst + i, m, _mm512_or_si512(lw, _mm512_maskz_slli_epi32(0xFFFF, hw, 16)));
  }
}

inline __m512bh bcast_pair(const uint16_t* p) {
  uint32_t v;
  __builtin_memcpy(&v, p, 4);
  return (__m512bh)_mm512_set1_epi32(static_cast<int>(v));
}
inline __m512bh bcast_pair(const uint32_t* p) {
  return (__m512bh)_mm512_set1_epi32(static_cast<int>(*p));
}
template <bool Full>
inline __m512bh ld_pairs(const uint32_t* p, M16 m) {
  if constexpr (Full) {
    return (__m512bh)_mm512_loadu_si512(p);
  } else {
    return (__m512bh)_mm512_maskz_loadu_epi32(m, p);
  }
}
template <bool Full>
inline __m512 ldf(const float* p, M16 m) {
  if constexpr (Full) {
    return _mm512_loadu_ps(p);
  } else {
    return _mm512_maskz_loadu_ps(m, p);
  }
}
template <bool Full>
inline void stf(float* p, __m512 v, M16 m) {
  if constexpr (Full) {
    _mm512_storeu_ps(p, v);
  } else {
    _mm512_mask_storeu_ps(p, m, v);
  }
}
inline __m512 dp(__m512 acc, __m512bh a, __m512bh b) { return _mm512_dpbf16_ps(acc, a, b); }

// ---- forward ----------------------------------------------------------------------------------

// Window rows [ky0, ky1); ky0 > 0 continues the sums in out (as res_fwd_tile).
template <int P, bool Full>
inline void fwd_tile(float* out, const uint16_t* inp, const int64_t* offs, const uint32_t* wp,
                     const ConvDims& d, int co0, const M16* m, int ky0, int ky1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int kp = (d.k * d.cin + 1) / 2;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  __m512 acc[P][kNV];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) {
      acc[p][v] = ky0 == 0 ? _mm512_setzero_ps() : ldf<Full>(out + p * cout + co0 + v * 16, m[v]);
    }
  }
  const uint16_t* x[P];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) x[p] = inp + offs[p];
  for (int ky = ky0; ky < ky1; ++ky) {
    const uint32_t* wk = wp + static_cast<size_t>(ky) * kp * cout + co0;
    const size_t xo = ky * rs;
    for (int t = 0; t < kp; ++t) {
      __m512bh wv[kNV];
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) wv[v] = ld_pairs<Full>(wk + v * 16, m[v]);
#pragma GCC unroll 8
      for (int p = 0; p < P; ++p) {
        const __m512bh xv = bcast_pair(x[p] + xo + 2 * t);
#pragma GCC unroll 4
        for (int v = 0; v < kNV; ++v) acc[p][v] = dp(acc[p][v], xv, wv[v]);
      }
      wk += cout;
    }
  }
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) stf<Full>(out + p * cout + co0 + v * 16, acc[p][v], m[v]);
  }
}

template <int P>
inline void fwd_pick(int p, bool full, float* out, const uint16_t* inp, const int64_t* offs,
                     const uint32_t* wp, const ConvDims& d, int co0, const M16* m, int ky0,
                     int ky1) {
  if (p == P) {
    if (full) {
      fwd_tile<P, true>(out, inp, offs, wp, d, co0, m, ky0, ky1);
    } else {
      fwd_tile<P, false>(out, inp, offs, wp, d, co0, m, ky0, ky1);
    }
  } else if constexpr (P > 1) {
    fwd_pick<P - 1>(p, full, out, inp, offs, wp, d, co0, m, ky0, ky1);
  }
}

// Pairs of weight rows per pass over the pixels: the same bytes as the fp32 kernel's kFwdRun.
constexpr int kFwdPairs = 512;

void conv_fwd_bf16_rb(float* out, const uint16_t* inp, const int64_t* offs, const uint32_t* wp,
                      const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int kp = (d.k * d.cin + 1) / 2;
  const int rows = kp >= kFwdPairs ? 1 : kFwdPairs / kp;
  for (int c = co0; c < co1; c += kCB) {
    const int left = co1 - c;
    M16 m[kNV];
    for (int v = 0; v < kNV; ++v) m[v] = mask16(left - v * 16);
    for (int ky0 = 0; ky0 < d.k; ky0 += rows) {
      const int ky1 = std::min(ky0 + rows, d.k);
      for (int64_t q = q0; q < q1; q += kP) {
        const int n = static_cast<int>(q1 - q < kP ? q1 - q : kP);
        fwd_pick<kP>(n, left >= kCB, out + static_cast<size_t>(q) * cout, inp, offs + q, wp, d, c,
                     m, ky0, ky1);
      }
    }
  }
}

// ---- input gradient (scatter, one tap of P pixels) --------------------------------------------

template <int P, bool Full>
inline void bwdi_tile(float* dinp, const uint16_t* dout, const int64_t* offs, const uint32_t* wtp,
                      const ConvDims& d, int ci0, const M16* m, int ky, int kx) {
  const size_t cin = static_cast<size_t>(d.cin);
  const int cop = (d.cout + 1) / 2;
  const size_t ldo = 2 * static_cast<size_t>(cop);
  __m512 acc[P][kNV];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) acc[p][v] = _mm512_setzero_ps();
  }
  const uint32_t* wk = wtp + static_cast<size_t>(ky * d.k + kx) * cop * cin + ci0;
  for (int t = 0; t < cop; ++t) {
    __m512bh wv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) wv[v] = ld_pairs<Full>(wk + v * 16, m[v]);
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) {
      const __m512bh g = bcast_pair(dout + p * ldo + 2 * t);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[p][v] = dp(acc[p][v], g, wv[v]);
    }
    wk += cin;
  }
  const size_t tap = (static_cast<size_t>(ky) * d.iwp + kx) * cin + ci0;
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
    float* dst = dinp + offs[p] + tap;
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) {
      stf<Full>(dst + v * 16, _mm512_add_ps(ldf<Full>(dst + v * 16, m[v]), acc[p][v]), m[v]);
    }
  }
}

template <int P>
inline void bwdi_pick(int p, bool full, float* dinp, const uint16_t* dout, const int64_t* offs,
                      const uint32_t* wtp, const ConvDims& d, int ci0, const M16* m, int ky,
                      int kx) {
  if (p == P) {
    if (full) {
      bwdi_tile<P, true>(dinp, dout, offs, wtp, d, ci0, m, ky, kx);
    } else {
      bwdi_tile<P, false>(dinp, dout, offs, wtp, d, ci0, m, ky, kx);
    }
  } else if constexpr (P > 1) {
    bwdi_pick<P - 1>(p, full, dinp, dout, offs, wtp, d, ci0, m, ky, kx);
  }
}

void conv_bwd_input_bf16_rb(float* dinp, const uint16_t* dout, const int64_t* offs,
                            const uint32_t* wtp, const ConvDims& d, int64_t q0, int64_t q1,
                            int ci0, int ci1) {
  const size_t ldo = 2 * static_cast<size_t>((d.cout + 1) / 2);
  for (int c = ci0; c < ci1; c += kCB) {
    const int left = ci1 - c;
    M16 m[kNV];
    for (int v = 0; v < kNV; ++v) m[v] = mask16(left - v * 16);
    for (int ky = 0; ky < d.k; ++ky) {
      for (int kx = 0; kx < d.k; ++kx) {
        for (int64_t q = q0; q < q1; q += kP) {
          const int n = static_cast<int>(q1 - q < kP ? q1 - q : kP);
          bwdi_pick<kP>(n, left >= kCB, dinp, dout + static_cast<size_t>(q) * ldo, offs + q, wtp,
                        d, c, m, ky, kx);
        }
      }
    }
  }
}

// ---- weight gradient over image pairs ---------------------------------------------------------

// dw: row (ky, j0) of the (K, K Cin, Cout) view + co0; x = inp2 + ky row offset + j0.
template <int C, bool Full>
inline void wgrad_tile(float* dw, const uint32_t* x, const int64_t* offs, const uint32_t* dout2,
                       const ConvDims& d, int64_t q0, int64_t q1, int co0, const M16* m) {
  const size_t cout = static_cast<size_t>(d.cout);
  __m512 acc[C][kNV];
#pragma GCC unroll 8
  for (int c = 0; c < C; ++c) {
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) acc[c][v] = ldf<Full>(dw + c * cout + v * 16, m[v]);
  }
  const uint32_t* g = dout2 + static_cast<size_t>(q0) * cout + co0;
  for (int64_t q = q0; q < q1; ++q) {
    __m512bh gv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) gv[v] = ld_pairs<Full>(g + v * 16, m[v]);
    const uint32_t* xq = x + offs[q];
#pragma GCC unroll 8
    for (int c = 0; c < C; ++c) {
      const __m512bh xv = bcast_pair(xq + c);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[c][v] = dp(acc[c][v], xv, gv[v]);
    }
    g += cout;
  }
#pragma GCC unroll 8
  for (int c = 0; c < C; ++c) {
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) stf<Full>(dw + c * cout + v * 16, acc[c][v], m[v]);
  }
}

template <int C>
inline void wgrad_pick(int c, bool full, float* dw, const uint32_t* x, const int64_t* offs,
                       const uint32_t* dout2, const ConvDims& d, int64_t q0, int64_t q1, int co0,
                       const M16* m) {
  if (c == C) {
    if (full) {
      wgrad_tile<C, true>(dw, x, offs, dout2, d, q0, q1, co0, m);
    } else {
      wgrad_tile<C, false>(dw, x, offs, dout2, d, q0, q1, co0, m);
    }
  } else if constexpr (C > 1) {
    wgrad_pick<C - 1>(c, full, dw, x, offs, dout2, d, q0, q1, co0, m);
  }
}

// Pixel pairs per pass: the pass's input runs (pass x K Cin pairs) stay in L2, as the fp32
// kernel's kWgradPassFloats.
constexpr int64_t kWgradPassPairs = 65536;

void conv_wgrad_bf16_rb(float* dw, const uint32_t* inp2, const int64_t* offs2,
                        const uint32_t* dout2, const ConvDims& d, int64_t q0, int64_t q1, int co0,
                        int co1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  const int64_t pass = std::clamp<int64_t>(kWgradPassPairs / run, 32, 1024);
  for (int64_t p0 = q0; p0 < q1; p0 += pass) {
    const int64_t p1 = q1 - p0 < pass ? q1 : p0 + pass;
    for (int c = co0; c < co1; c += kCB) {
      const int left = co1 - c;
      M16 m[kNV];
      for (int v = 0; v < kNV; ++v) m[v] = mask16(left - v * 16);
      for (int ky = 0; ky < d.k; ++ky) {
        for (int j = 0; j < run; j += kC) {
          const int n = run - j < kC ? run - j : kC;
          wgrad_pick<kC>(n, left >= kCB, dw + (static_cast<size_t>(ky) * run + j) * cout + c,
                         inp2 + ky * rs + j, offs2, dout2, d, p0, p1, c, m);
        }
      }
    }
  }
}

}  // namespace

void fill_res_avx512bf16(ResTable& t) {
  fill_res_avx512(t);  // the fp32 entries, bit for bit
  t.isa = Isa::avx512bf16;
  t.to_bf16 = to_bf16_rb;
  t.pack_pairs = pack_pairs_rb;
  t.conv_fwd_bf16 = conv_fwd_bf16_rb;
  t.conv_bwd_input_bf16 = conv_bwd_input_bf16_rb;
  t.conv_wgrad_bf16 = conv_wgrad_bf16_rb;
}

}  // namespace hands::kernels
