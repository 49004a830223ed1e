// SIMD microkernels written once over a vector-traits type T and instantiated by each ISA
// translation unit (avx2.cpp, avx512.cpp) with its own compile flags. Everything here lives in an
// anonymous namespace so no symbol compiled with one ISA's flags can be picked by the linker for
// another; include nothing here that defines inline functions with external linkage.
//
// T provides: V (vector), M (lane mask), L (lanes), zero, set1, ld<Full>(p, m), st<Full>(p, v, m),
// bcast, fma, add, sub, mul, div, sqrt, max, mask(n) (first n lanes, n may be <= 0 or > L), hsum,
// and the register tiles kConvP, kWgradC, kLinRows, kLinCols, kLinKv.
#pragma once
#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {
namespace {

// ---- conv3x3 forward: P output pixels x 2 vectors of output channels ------------------------

// out: output pixel (oy, ox0), channel 0. in: input pixel (oy * S, ox0 * S), channel 0.
// CIN / S are compile-time when non-zero (lets the pixel offsets be immediate displacements).
template <class T, int P, bool Full, int CIN, int S>
inline void conv3x3_fwd_tile(float* out, const float* in, const float* w, const float* bias,
                             const Conv3x3Dims& d, int oc0, typename T::M m0, typename T::M m1,
                             bool relu) {
  using V = typename T::V;
  constexpr int L = T::L;
  const int cin = CIN ? CIN : d.cin;
  const int stride = S ? S : d.stride;
  const size_t xs = static_cast<size_t>(stride) * cin;  // between neighbouring output pixels
  const size_t rs = static_cast<size_t>(d.iw) * cin;    // between input rows
  const size_t cout = d.cout;
  V acc0[P], acc1[P];
  const V b0 = bias ? T::template ld<Full>(bias + oc0, m0) : T::zero();
  const V b1 = bias ? T::template ld<Full>(bias + oc0 + L, m1) : T::zero();
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    acc0[p] = b0;
    acc1[p] = b1;
  }
  // Channels-last makes (kx, ci) one contiguous run of 3 * cin floats in both the input row and
  // the weight's (ky) slab, so each kernel row is a single loop.
  const int run = 3 * cin;
  for (int ky = 0; ky < 3; ++ky) {
    const float* x = in + ky * rs;
    const float* wk = w + static_cast<size_t>(ky) * run * cout + oc0;
    for (int j = 0; j < run; ++j) {
      const V w0 = T::template ld<Full>(wk, m0);
      const V w1 = T::template ld<Full>(wk + L, m1);
#pragma GCC unroll 16
      for (int p = 0; p < P; ++p) {
        const V xv = T::bcast(x + p * xs + j);
        acc0[p] = T::fma(xv, w0, acc0[p]);
        acc1[p] = T::fma(xv, w1, acc1[p]);
      }
      wk += cout;
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    V r0 = acc0[p], r1 = acc1[p];
    if (relu) {
      r0 = T::max(r0, T::zero());
      r1 = T::max(r1, T::zero());
    }
    T::template st<Full>(out + p * cout + oc0, r0, m0);
    T::template st<Full>(out + p * cout + oc0 + L, r1, m1);
  }
}

// Picks the instantiation for a runtime pixel count p (1 <= p <= P).
template <class T, int P, int CIN, int S>
inline void conv3x3_fwd_pick(int p, bool full, float* out, const float* in, const float* w,
                             const float* bias, const Conv3x3Dims& d, int oc0, typename T::M m0,
                             typename T::M m1, bool relu) {
  if (p == P) {
    if (full) {
      conv3x3_fwd_tile<T, P, true, CIN, S>(out, in, w, bias, d, oc0, m0, m1, relu);
    } else {
      conv3x3_fwd_tile<T, P, false, CIN, S>(out, in, w, bias, d, oc0, m0, m1, relu);
    }
  } else if constexpr (P > 1) {
    conv3x3_fwd_pick<T, P - 1, CIN, S>(p, full, out, in, w, bias, d, oc0, m0, m1, relu);
  }
}

template <class T, int CIN, int S>
void conv3x3_fwd_rows(float* out, const float* in, const float* w, const float* bias,
                      const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  constexpr int L = T::L;
  constexpr int PMAX = T::kConvP;
  // Balanced pixel blocks along W: no short ragged tile that would leave the FMA pipes
  // latency-bound.
  const int nb = (d.ow + PMAX - 1) / PMAX;
  for (int oy = oy0; oy < oy1; ++oy) {
    float* orow = out + static_cast<size_t>(oy) * d.ow * d.cout;
    const float* irow = in + static_cast<size_t>(oy) * d.stride * d.iw * d.cin;
    for (int blk = 0; blk < nb; ++blk) {
      const int ox0 = blk * d.ow / nb, ox1 = (blk + 1) * d.ow / nb;
      for (int oc0 = 0; oc0 < d.cout; oc0 += 2 * L) {
        const int left = d.cout - oc0;
        conv3x3_fwd_pick<T, PMAX, CIN, S>(
            ox1 - ox0, left >= 2 * L, orow + static_cast<size_t>(ox0) * d.cout,
            irow + static_cast<size_t>(ox0) * d.stride * d.cin, w, bias, d, oc0, T::mask(left),
            T::mask(left - L), relu);
      }
    }
  }
}

template <class T>
void conv3x3_fwd_impl(float* out, const float* in, const float* w, const float* bias,
                      const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  if (d.cin == 32 && d.stride == 1) {
    conv3x3_fwd_rows<T, 32, 1>(out, in, w, bias, d, oy0, oy1, relu);
  } else if (d.cin == 9 && d.stride == 2) {
    conv3x3_fwd_rows<T, 9, 2>(out, in, w, bias, d, oy0, oy1, relu);
  } else {
    conv3x3_fwd_rows<T, 0, 0>(out, in, w, bias, d, oy0, oy1, relu);
  }
}

// ---- conv3x3 weight gradient: C input channels x 2 vectors of output channels ---------------

// dw: row (ky, j0) of the (3, 3 Cin, Cout) view, channel oc0. in: sample's pixel (ky, 0) + j0
// (j = kx Cin + ci). dout: + oc0.
template <class T, int C, bool Full>
inline void conv3x3_wgrad_tile(float* dw, const float* in, const float* dout,
                               const Conv3x3Dims& d, typename T::M m0, typename T::M m1) {
  using V = typename T::V;
  constexpr int L = T::L;
  const size_t cout = d.cout;
  const size_t xs = static_cast<size_t>(d.stride) * d.cin;
  const size_t rs = static_cast<size_t>(d.stride) * d.iw * d.cin;
  V a0[C], a1[C];
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    a0[c] = T::template ld<Full>(dw + c * cout, m0);
    a1[c] = T::template ld<Full>(dw + c * cout + L, m1);
  }
  for (int oy = 0; oy < d.oh; ++oy) {
    const float* x = in + oy * rs;
    const float* g = dout + oy * d.ow * cout;
    for (int ox = 0; ox < d.ow; ++ox) {
      const V g0 = T::template ld<Full>(g, m0);
      const V g1 = T::template ld<Full>(g + L, m1);
#pragma GCC unroll 16
      for (int c = 0; c < C; ++c) {
        const V xv = T::bcast(x + c);
        a0[c] = T::fma(xv, g0, a0[c]);
        a1[c] = T::fma(xv, g1, a1[c]);
      }
      x += xs;
      g += cout;
    }
  }
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    T::template st<Full>(dw + c * cout, a0[c], m0);
    T::template st<Full>(dw + c * cout + L, a1[c], m1);
  }
}

template <class T, int C>
inline void conv3x3_wgrad_pick(int c, bool full, float* dw, const float* in, const float* dout,
                               const Conv3x3Dims& d, typename T::M m0, typename T::M m1) {
  if (c == C) {
    if (full) {
      conv3x3_wgrad_tile<T, C, true>(dw, in, dout, d, m0, m1);
    } else {
      conv3x3_wgrad_tile<T, C, false>(dw, in, dout, d, m0, m1);
    }
  } else if constexpr (C > 1) {
    conv3x3_wgrad_pick<T, C - 1>(c, full, dw, in, dout, d, m0, m1);
  }
}

template <class T>
void conv3x3_wgrad_impl(float* dw, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d) {
  using V = typename T::V;
  constexpr int L = T::L;
  constexpr int CMAX = T::kWgradC;
  // As in the forward, (kx, ci) is one contiguous run of 3 * cin per kernel row ky.
  const int run = 3 * d.cin;
  const int nb = (run + CMAX - 1) / CMAX;
  for (int ky = 0; ky < 3; ++ky) {
    const float* xk = in + static_cast<size_t>(ky) * d.iw * d.cin;
    for (int blk = 0; blk < nb; ++blk) {
      const int c0 = blk * run / nb, c1 = (blk + 1) * run / nb;
      for (int oc0 = 0; oc0 < d.cout; oc0 += 2 * L) {
        const int left = d.cout - oc0;
        conv3x3_wgrad_pick<T, CMAX>(c1 - c0, left >= 2 * L,
                                    dw + (static_cast<size_t>(ky) * run + c0) * d.cout + oc0,
                                    xk + c0, dout + oc0, d, T::mask(left), T::mask(left - L));
      }
    }
  }
  if (db) {
    for (int oc0 = 0; oc0 < d.cout; oc0 += L) {
      const auto m = T::mask(d.cout - oc0);
      V s0 = T::zero(), s1 = T::zero();
      const size_t npix = static_cast<size_t>(d.oh) * d.ow;
      size_t i = 0;
      for (; i + 1 < npix; i += 2) {
        s0 = T::add(s0, T::template ld<false>(dout + i * d.cout + oc0, m));
        s1 = T::add(s1, T::template ld<false>(dout + (i + 1) * d.cout + oc0, m));
      }
      if (i < npix) s0 = T::add(s0, T::template ld<false>(dout + i * d.cout + oc0, m));
      T::template st<false>(db + oc0, T::add(T::template ld<false>(db + oc0, m), T::add(s0, s1)),
                            m);
    }
  }
}

// ---- Adam -------------------------------------------------------------------------------------

template <class T, bool Full>
inline void adam_vec(float* p, float* m, float* v, const float* g, typename T::M mk,
                     const AdamStep& s) {
  using V = typename T::V;
  const V gv = T::template ld<Full>(g, mk);
  const V mv = T::add(T::mul(T::set1(s.beta1), T::template ld<Full>(m, mk)),
                      T::mul(T::set1(s.one_minus_beta1), gv));
  const V vv = T::add(T::mul(T::set1(s.beta2), T::template ld<Full>(v, mk)),
                      T::mul(T::mul(T::set1(s.one_minus_beta2), gv), gv));
  const V denom = T::add(T::div(T::sqrt(vv), T::set1(s.bc2_sqrt)), T::set1(s.eps));
  const V pv =
      T::sub(T::template ld<Full>(p, mk), T::div(T::mul(T::set1(s.step_size), mv), denom));
  T::template st<Full>(m, mv, mk);
  T::template st<Full>(v, vv, mk);
  T::template st<Full>(p, pv, mk);
}

template <class T>
void adam_impl(float* p, float* m, float* v, const float* g, size_t n, const AdamStep& s) {
  constexpr int L = T::L;
  size_t i = 0;
  const auto all = T::mask(L);
  for (; i + L <= n; i += L) adam_vec<T, true>(p + i, m + i, v + i, g + i, all, s);
  if (i < n) adam_vec<T, false>(p + i, m + i, v + i, g + i, T::mask(static_cast<int>(n - i)), s);
}

// ---- Linear: y = x w^T + b as blocked dot products over k ------------------------------------

template <class T, int R, int N>
inline void linear_fwd_tile(float* y, const float* x, const float* w, int k, int n, int k0,
                            int k1) {
  using V = typename T::V;
  constexpr int L = T::L;
  V acc[R][N];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) acc[r][j] = T::zero();
  }
  const auto all = T::mask(L);
  int i = k0;
  for (; i + L <= k1; i += L) {
    V xv[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) xv[r] = T::template ld<true>(x + static_cast<size_t>(r) * k + i, all);
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) {
      const V wv = T::template ld<true>(w + static_cast<size_t>(j) * k + i, all);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) acc[r][j] = T::fma(xv[r], wv, acc[r][j]);
    }
  }
  if (i < k1) {
    const auto mk = T::mask(k1 - i);
    V xv[R];
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) xv[r] = T::template ld<false>(x + static_cast<size_t>(r) * k + i, mk);
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) {
      const V wv = T::template ld<false>(w + static_cast<size_t>(j) * k + i, mk);
#pragma GCC unroll 8
      for (int r = 0; r < R; ++r) acc[r][j] = T::fma(xv[r], wv, acc[r][j]);
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int j = 0; j < N; ++j) y[static_cast<size_t>(r) * n + j] += T::hsum(acc[r][j]);
  }
}

template <class T, int R, int N>
inline void linear_fwd_pick(int r, int nn, float* y, const float* x, const float* w, int k, int n,
                            int k0, int k1) {
  if (r == R) {
    if (nn == N) {
      linear_fwd_tile<T, R, N>(y, x, w, k, n, k0, k1);
    } else if constexpr (N > 1) {
      linear_fwd_pick<T, R, N - 1>(r, nn, y, x, w, k, n, k0, k1);
    }
  } else if constexpr (R > 1) {
    linear_fwd_pick<T, R - 1, N>(r, nn, y, x, w, k, n, k0, k1);
  }
}

template <class T>
void linear_fwd_impl(float* y, const float* x, const float* w, const float* b, int rows, int k,
                     int n) {
  constexpr int R = T::kLinRows, N = T::kLinCols;
  // k block KB and column block nb: the w block (nb x KB) stays in L2 across the row tiles, so w
  // is read from memory once per call rather than once per row tile (a 1024 x 1024 w is 4 MB).
  // Every element still sums its k blocks in order, each as one tile's dot product: the result
  // does not depend on nb.
  constexpr int KB = 2048;
  constexpr size_t kL2Block = size_t{384} << 10;
  const int kb = k < KB ? k : KB;
  const size_t wbytes = sizeof(float) * static_cast<size_t>(n) * static_cast<size_t>(kb);
  const int blocks = static_cast<int>((wbytes + kL2Block - 1) / kL2Block);
  const int nb = ((n + blocks - 1) / blocks + N - 1) / N * N;
  for (int r = 0; r < rows; ++r) {
    for (int j = 0; j < n; ++j) y[static_cast<size_t>(r) * n + j] = b ? b[j] : 0.0f;
  }
  for (int k0 = 0; k0 < k; k0 += KB) {
    const int k1 = k0 + KB < k ? k0 + KB : k;
    for (int jb = 0; jb < n; jb += nb) {
      const int jend = n - jb < nb ? n : jb + nb;
      for (int r0 = 0; r0 < rows; r0 += R) {
        const int rr = rows - r0 < R ? rows - r0 : R;
        for (int j0 = jb; j0 < jend; j0 += N) {
          const int nn = jend - j0 < N ? jend - j0 : N;
          linear_fwd_pick<T, R, N>(rr, nn, y + static_cast<size_t>(r0) * n + j0,
                                   x + static_cast<size_t>(r0) * k, w + static_cast<size_t>(j0) * k,
                                   k, n, k0, k1);
        }
      }
    }
  }
}

// dx tile: R rows x KV vectors of columns starting at i0; `cols` valid columns.
template <class T, int R, bool Full>
inline void linear_bwd_input_tile(float* dx, const float* dy, const float* w, int k, int n,
                                  int cols) {
  using V = typename T::V;
  constexpr int L = T::L, KV = T::kLinKv;
  typename T::M mk[KV];
#pragma GCC unroll 8
  for (int v = 0; v < KV; ++v) mk[v] = T::mask(cols - v * L);
  V acc[R][KV];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) acc[r][v] = T::zero();
  }
  for (int j = 0; j < n; ++j) {
    V wv[KV];
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) wv[v] = T::template ld<Full>(w + static_cast<size_t>(j) * k + v * L, mk[v]);
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      const V g = T::bcast(dy + static_cast<size_t>(r) * n + j);
#pragma GCC unroll 8
      for (int v = 0; v < KV; ++v) acc[r][v] = T::fma(g, wv[v], acc[r][v]);
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) T::template st<Full>(dx + static_cast<size_t>(r) * k + v * L, acc[r][v], mk[v]);
  }
}

template <class T, int R>
inline void linear_bwd_input_pick(int r, bool full, float* dx, const float* dy, const float* w,
                                  int k, int n, int cols) {
  if (r == R) {
    if (full) {
      linear_bwd_input_tile<T, R, true>(dx, dy, w, k, n, cols);
    } else {
      linear_bwd_input_tile<T, R, false>(dx, dy, w, k, n, cols);
    }
  } else if constexpr (R > 1) {
    linear_bwd_input_pick<T, R - 1>(r, full, dx, dy, w, k, n, cols);
  }
}

template <class T>
void linear_bwd_input_impl(float* dx, const float* dy, const float* w, int rows, int k, int n) {
  constexpr int R = T::kLinRows, KW = T::kLinKv * T::L;
  for (int i0 = 0; i0 < k; i0 += KW) {
    const int cols = k - i0 < KW ? k - i0 : KW;
    for (int r0 = 0; r0 < rows; r0 += R) {
      const int rr = rows - r0 < R ? rows - r0 : R;
      linear_bwd_input_pick<T, R>(rr, cols == KW, dx + static_cast<size_t>(r0) * k + i0,
                                  dy + static_cast<size_t>(r0) * n, w + i0, k, n, cols);
    }
  }
}

// dw tile: J rows of dw x KV vectors of columns; sums over all `rows` of dy and x in order.
template <class T, int J, bool Full>
inline void linear_bwd_weight_tile(float* dw, const float* dy, const float* x, int rows, int k,
                                   int n, int cols) {
  using V = typename T::V;
  constexpr int L = T::L, KV = T::kLinKv;
  typename T::M mk[KV];
#pragma GCC unroll 8
  for (int v = 0; v < KV; ++v) mk[v] = T::mask(cols - v * L);
  V acc[J][KV];
#pragma GCC unroll 8
  for (int j = 0; j < J; ++j) {
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) acc[j][v] = T::template ld<Full>(dw + static_cast<size_t>(j) * k + v * L, mk[v]);
  }
  for (int r = 0; r < rows; ++r) {
    V xv[KV];
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) xv[v] = T::template ld<Full>(x + static_cast<size_t>(r) * k + v * L, mk[v]);
#pragma GCC unroll 8
    for (int j = 0; j < J; ++j) {
      const V g = T::bcast(dy + static_cast<size_t>(r) * n + j);
#pragma GCC unroll 8
      for (int v = 0; v < KV; ++v) acc[j][v] = T::fma(g, xv[v], acc[j][v]);
    }
  }
#pragma GCC unroll 8
  for (int j = 0; j < J; ++j) {
#pragma GCC unroll 8
    for (int v = 0; v < KV; ++v) T::template st<Full>(dw + static_cast<size_t>(j) * k + v * L, acc[j][v], mk[v]);
  }
}

template <class T, int J>
inline void linear_bwd_weight_pick(int j, bool full, float* dw, const float* dy, const float* x,
                                   int rows, int k, int n, int cols) {
  if (j == J) {
    if (full) {
      linear_bwd_weight_tile<T, J, true>(dw, dy, x, rows, k, n, cols);
    } else {
      linear_bwd_weight_tile<T, J, false>(dw, dy, x, rows, k, n, cols);
    }
  } else if constexpr (J > 1) {
    linear_bwd_weight_pick<T, J - 1>(j, full, dw, dy, x, rows, k, n, cols);
  }
}

template <class T>
void linear_bwd_weight_impl(float* dw, const float* dy, const float* x, int rows, int k, int n,
                            int col0, int cols) {
  constexpr int J = T::kLinCols, KW = T::kLinKv * T::L;
  for (int i0 = col0; i0 < col0 + cols; i0 += KW) {
    const int cc = col0 + cols - i0 < KW ? col0 + cols - i0 : KW;
    for (int j0 = 0; j0 < n; j0 += J) {
      const int jj = n - j0 < J ? n - j0 : J;
      linear_bwd_weight_pick<T, J>(jj, cc == KW, dw + static_cast<size_t>(j0) * k + i0,
                                   dy + j0, x + i0, rows, k, n, cc);
    }
  }
}

// ---- uint8 pixels -> x / 255 - 0.5 ------------------------------------------------------------

template <class T>
void u8_to_centered_impl(float* out, const uint8_t* in, size_t n) {
  constexpr int L = T::L;
  const auto all = T::mask(L);
  const typename T::V k255 = T::set1(255.0f), half = T::set1(0.5f);
  size_t i = 0;
  for (; i + L <= n; i += L) {
    T::template st<true>(out + i, T::sub(T::div(T::u8_to_float(in + i), k255), half), all);
  }
  for (; i < n; ++i) {
    // The tail through a one-lane mask keeps this file free of scalar library calls.
    const auto m = T::mask(1);
    T::template st<false>(out + i, T::sub(T::div(T::set1(static_cast<float>(in[i])), k255), half), m);
  }
}

// ---- FMA peak: independent chains, enough to cover FMA latency x throughput ------------------

template <class T, int Chains>
double fma_peak_impl(int64_t iters) {
  using V = typename T::V;
  V acc[Chains];
#pragma GCC unroll 32
  for (int c = 0; c < Chains; ++c) acc[c] = T::set1(1.0f + 0.001f * static_cast<float>(c));
  const V b = T::set1(0.999999f), c0 = T::set1(1e-7f);
  for (int64_t i = 0; i < iters; ++i) {
#pragma GCC unroll 32
    for (int c = 0; c < Chains; ++c) acc[c] = T::fma(acc[c], b, c0);
  }
  V s = acc[0];
#pragma GCC unroll 32
  for (int c = 1; c < Chains; ++c) s = T::add(s, acc[c]);
  volatile float sink = T::hsum(s);
  (void)sink;
  return 2.0 * T::L * Chains * static_cast<double>(iters);
}

}  // namespace
}  // namespace hands::kernels
