// Winograd F(m x m, 3 x 3) with bf16 products on VDPBF16PS (the wino*_fwd_bf16 entries of
// isa_table.hpp), compiled with the avx512bf16.cpp flags. The transforms are the fp32 ones of
// winograd_impl.hpp (WinoF2 / WinoF4 on 16 channels per vector); what changes is where the data
// is rounded: the transformed input tile is rounded to bf16 as it is stored (one VCVTNEPS2BF16
// per 16 channels), the transformed weights arrive as bf16 pairs, the alpha^2 GEMMs sum pairs of
// products in fp32 (P tiles x 32 output channels, 24 accumulators), and M is transformed back in
// fp32. The scalar twin is wino_fwd_bf16_ref in winograd.cpp; the bound is in test_winograd.cpp.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

#include "learn/kernels/avx512_traits.hpp"
#include "learn/kernels/winograd_impl.hpp"

namespace hands::kernels {
namespace {

using T = Avx512;
using V = __m512;
using M16 = __mmask16;

// 16 channels from c of one pixel as fp32: from fp32, or from bf16 (exact widening).
inline V ld_px(const float* p, M16 m) { return _mm512_maskz_loadu_ps(m, p); }
inline V ld_px(const uint16_t* p, M16 m) {
  const __m512i w = _mm512_maskz_cvtepu16_epi32(0xFFFF, _mm256_maskz_loadu_epi16(m, p));
  return _mm512_castsi512_ps(_mm512_maskz_slli_epi32(0xFFFF, w, 16));
}
inline __m256i cvt16(V v) { return (__m256i)_mm512_cvtneps_pbh(v); }

// One input tile, channels [c0, c0 + 16) of img (h, w, nc) at (y0, x0) (zero outside):
// v[xi * xs] = bf16((B^T d B)[xi]), 16 bf16 per xi under the store mask ms (lanes the load mask
// ml leaves out are zero, so the pair padding beyond Cin stores zeros).
template <class F, class In>
inline void input_tile_bf16(uint16_t* v, size_t xs, const In* img, int h, int w, int nc, int y0,
                            int x0, M16 ml, M16 ms) {
  const In* base = img + (static_cast<ptrdiff_t>(y0) * w + x0) * nc;
  const ptrdiff_t rs = static_cast<ptrdiff_t>(w) * nc;
  wino_input_transform<T, F>(
      h, w, y0, x0, [&](int p, int q) { return ld_px(base + p * rs + q * nc, ml); },
      [&](int xi, V x) { _mm256_mask_storeu_epi16(v + xi * xs, ms, cvt16(x)); });
}

inline void st_px(float* p, V v, M16 m) { _mm512_mask_storeu_ps(p, m, v); }
inline void st_px(uint16_t* p, V v, M16 m) { _mm256_mask_storeu_epi16(p, m, cvt16(v)); }

// One output tile, channels [c0, c0 + 16): out pixels (oy0 + i, ox0 + j) inside (oh, ow) of
// out (oh, ow, nc) = [relu]((A^T M A)[i][j] + bias) (bf16 out: rounded once, at the store).
template <class F, class Out>
inline void output_tile_bf16(Out* out, int oh, int ow, int nc, int oy0, int ox0, const float* mb,
                             size_t xs, const float* bias, bool relu, M16 mk) {
  const V b = bias ? _mm512_maskz_loadu_ps(mk, bias) : T::zero();
  Out* base = out + (static_cast<size_t>(oy0) * ow + ox0) * nc;
  wino_output_transform<T, F>(
      oh, ow, oy0, ox0, b, relu, [&](int xi) { return _mm512_loadu_ps(mb + xi * xs); },
      [&](int i, int j, V r) { st_px(base + (static_cast<size_t>(i) * ow + j) * nc, r, mk); });
}

// mo (P, cop)[:, oc0 .. oc0 + 32) = sum over cp pairs of vi (P, 2 cp) bf16 . up (cp, cop) pairs.
template <int P>
inline void gemm_tile_bf16(float* mo, const uint16_t* vi, const uint32_t* up, int cp, int cop) {
  V acc0[P], acc1[P];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    acc0[p] = T::zero();
    acc1[p] = T::zero();
  }
  const int vs = 2 * cp;
  for (int t = 0; t < cp; ++t) {
    const __m512bh w0 = (__m512bh)_mm512_loadu_si512(up + static_cast<size_t>(t) * cop);
    const __m512bh w1 = (__m512bh)_mm512_loadu_si512(up + static_cast<size_t>(t) * cop + 16);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      uint32_t pair;
      __builtin_memcpy(&pair, vi + p * vs + 2 * t, 4);
      const __m512bh xv = (__m512bh)_mm512_set1_epi32(static_cast<int>(pair));
      acc0[p] = _mm512_dpbf16_ps(acc0[p], xv, w0);
      acc1[p] = _mm512_dpbf16_ps(acc1[p], xv, w1);
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    _mm512_storeu_ps(mo + p * cop, acc0[p]);
    _mm512_storeu_ps(mo + p * cop + 16, acc1[p]);
  }
}

template <int P>
inline void gemm_pick_bf16(int p, float* mo, const uint16_t* vi, const uint32_t* up, int cp,
                           int cop) {
  if (p == P) {
    gemm_tile_bf16<P>(mo, vi, up, cp, cop);
  } else if constexpr (P > 1) {
    gemm_pick_bf16<P - 1>(p, mo, vi, up, cp, cop);
  }
}

// The tiles of rows [ty0, ty1) in balanced groups of at most kWinoGroup tiles, as
// wino_fwd_impl: input transforms -> (A2, G, 2 CP) bf16, alpha^2 GEMMs -> (A2, G, COP) fp32,
// output transforms (+ bias, ReLU) into the image.
template <class F, class In, class Out>
void wino_fwd_bf16_impl(Out* out, const In* in, const uint32_t* up, const float* bias,
                        const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu,
                        float* scratch) {
  constexpr int L = 16, m = F::m, a = F::a, A2 = a * a, G = kWinoGroup;
  static_assert(G <= 12, "24 accumulators");
  const int cin = d.cin, cout = d.cout, cp = (cin + 1) / 2, cop = (cout + 31) / 32 * 32;
  const int ntx = (d.ow + m - 1) / m, nt = (ty1 - ty0) * ntx;
  const int ng = (nt + G - 1) / G;
  for (int g = 0; g < ng; ++g) {
    const int t0 = g * nt / ng, t1 = (g + 1) * nt / ng, n = t1 - t0;
    uint16_t* vb = reinterpret_cast<uint16_t*>(scratch);
    float* mb = scratch + static_cast<size_t>(A2) * n * cp;
    const size_t vxs = static_cast<size_t>(n) * 2 * cp, mxs = static_cast<size_t>(n) * cop;
    for (int t = t0; t < t1; ++t) {
      const int y0 = (ty0 + t / ntx) * m - pad, x0 = (t % ntx) * m - pad;
      for (int c0 = 0; c0 < 2 * cp; c0 += L) {
        input_tile_bf16<F>(vb + static_cast<size_t>(t - t0) * 2 * cp + c0, vxs, in + c0, d.ih,
                           d.iw, cin, y0, x0, T::mask(cin - c0), T::mask(2 * cp - c0));
      }
    }
    for (int xi = 0; xi < A2; ++xi) {
      const uint32_t* ux = up + static_cast<size_t>(xi) * cp * cop;
      for (int oc0 = 0; oc0 < cop; oc0 += 2 * L) {
        gemm_pick_bf16<G>(n, mb + xi * mxs + oc0, vb + xi * vxs, ux + oc0, cp, cop);
      }
    }
    for (int t = t0; t < t1; ++t) {
      const int oy0 = (ty0 + t / ntx) * m, ox0 = (t % ntx) * m;
      for (int c0 = 0; c0 < cout; c0 += L) {
        output_tile_bf16<F>(out + c0, d.oh, d.ow, cout, oy0, ox0,
                            mb + static_cast<size_t>(t - t0) * cop + c0, mxs,
                            bias ? bias + c0 : nullptr, relu, T::mask(cout - c0));
      }
    }
  }
}

template <class F>
void wino_fwd_bf16_entry(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                         const uint32_t* up, const float* bias, const Conv3x3Dims& d, int pad,
                         int ty0, int ty1, bool relu, float* scratch) {
  if (in32) {
    if (out32) {
      wino_fwd_bf16_impl<F>(out32, in32, up, bias, d, pad, ty0, ty1, relu, scratch);
    } else {
      wino_fwd_bf16_impl<F>(out16, in32, up, bias, d, pad, ty0, ty1, relu, scratch);
    }
  } else if (out32) {
    wino_fwd_bf16_impl<F>(out32, in16, up, bias, d, pad, ty0, ty1, relu, scratch);
  } else {
    wino_fwd_bf16_impl<F>(out16, in16, up, bias, d, pad, ty0, ty1, relu, scratch);
  }
}

}  // namespace

void fill_winograd_avx512bf16(Table& t) {
  t.wino2_fwd_bf16 = wino_fwd_bf16_entry<WinoF2<Avx512>>;
  t.wino4_fwd_bf16 = wino_fwd_bf16_entry<WinoF4<Avx512>>;
}

}  // namespace hands::kernels
