// The ResNet microkernels (resnet_table.hpp) written once over a vector-traits type T (the
// avx512_traits.hpp Avx512, or resnet_avx2.cpp's traits) and instantiated by each ISA
// translation unit with its own flags. Everything is in an anonymous namespace (see
// simd_impl.hpp for why).
//
// Convolution as an implicit GEMM over the padded channels-last input: a register tile is P
// output pixels (anywhere in the batch: pixel q's window starts at offs[q], so 3 x 3 maps of
// the last stage still fill whole tiles) x NV vectors of output channels; the reduction runs
// over the K rows of the window, each a contiguous run of K Cin floats in both the input and
// the weight (K, K Cin, Cout).
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "learn/kernels/resnet_table.hpp"

namespace hands::kernels {
namespace {

template <class T>
struct ResTile {
  static constexpr int NV = T::L == 16 ? 4 : 2;  // vectors of channels per tile
  static constexpr int P = 6;                    // pixels (forward, input gradient)
  static constexpr int C = 6;                    // weight rows (weight gradient)
  static constexpr int CB = NV * T::L;           // channels per tile
};

// ---- forward ------------------------------------------------------------------------------

// Kernel rows [ky0, ky1) of the window; ky0 > 0 continues the sums stored in out (the same
// summation order as one pass over every row: rows in order, then (kx, ci)).
template <class T, int P, bool Full>
inline void res_fwd_tile(float* out, const float* inp, const int64_t* offs, const float* w,
                         const ConvDims& d, int co0, const typename T::M* m, int ky0, int ky1) {
  using V = typename T::V;
  constexpr int NV = ResTile<T>::NV, L = T::L;
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  V acc[P][NV];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) {
      acc[p][v] = ky0 == 0 ? T::zero() : T::template ld<Full>(out + p * cout + co0 + v * L, m[v]);
    }
  }
  const float* x[P];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) x[p] = inp + offs[p];
  for (int ky = ky0; ky < ky1; ++ky) {
    const float* wk = w + static_cast<size_t>(ky) * run * cout + co0;
    const size_t xo = ky * rs;
    for (int j = 0; j < run; ++j) {
      V wv[NV];
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) wv[v] = T::template ld<Full>(wk + v * L, m[v]);
#pragma GCC unroll 8
      for (int p = 0; p < P; ++p) {
        const V xv = T::bcast(x[p] + xo + j);
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) acc[p][v] = T::fma(xv, wv[v], acc[p][v]);
      }
      wk += cout;
    }
  }
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) T::template st<Full>(out + p * cout + co0 + v * L, acc[p][v], m[v]);
  }
}

template <class T, int P>
inline void res_fwd_pick(int p, bool full, float* out, const float* inp, const int64_t* offs,
                         const float* w, const ConvDims& d, int co0, const typename T::M* m,
                         int ky0, int ky1) {
  if (p == P) {
    if (full) {
      res_fwd_tile<T, P, true>(out, inp, offs, w, d, co0, m, ky0, ky1);
    } else {
      res_fwd_tile<T, P, false>(out, inp, offs, w, d, co0, m, ky0, ky1);
    }
  } else if constexpr (P > 1) {
    res_fwd_pick<T, P - 1>(p, full, out, inp, offs, w, d, co0, m, ky0, ky1);
  }
}

// Weight rows (K Cin-long runs) per pass over the pixels: one pass's weights (at most
// kFwdRun x CB floats, 128 KiB on AVX-512) stay in L2 while every pixel tile of the task reuses
// them; the deep stages' full slabs (up to 4608 x 64 floats) would not.
inline constexpr int kFwdRun = 512;

template <class T>
void res_conv_fwd_impl(float* out, const float* inp, const int64_t* offs, const float* w,
                       const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  constexpr int NV = ResTile<T>::NV, L = T::L, P = ResTile<T>::P, CB = ResTile<T>::CB;
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const int rows = run >= kFwdRun ? 1 : kFwdRun / run;
  for (int c = co0; c < co1; c += CB) {
    const int left = co1 - c;
    typename T::M m[NV];
    for (int v = 0; v < NV; ++v) m[v] = T::mask(left - v * L);
    for (int ky0 = 0; ky0 < d.k; ky0 += rows) {
      const int ky1 = ky0 + rows < d.k ? ky0 + rows : d.k;
      for (int64_t q = q0; q < q1; q += P) {
        const int n = static_cast<int>(q1 - q < P ? q1 - q : P);
        res_fwd_pick<T, P>(n, left >= CB, out + static_cast<size_t>(q) * cout, inp, offs + q, w,
                           d, c, m, ky0, ky1);
      }
    }
  }
}

// ---- input gradient (scatter) -------------------------------------------------------------

// One tap (ky, kx) of P pixels.
template <class T, int P, bool Full>
inline void res_bwdi_tile(float* dinp, const float* dout, const int64_t* offs, const float* wt,
                          const ConvDims& d, int ci0, const typename T::M* m, int ky, int kx) {
  using V = typename T::V;
  constexpr int NV = ResTile<T>::NV, L = T::L;
  const size_t cin = static_cast<size_t>(d.cin), cout = static_cast<size_t>(d.cout);
  {
    {
      V acc[P][NV];
#pragma GCC unroll 8
      for (int p = 0; p < P; ++p) {
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) acc[p][v] = T::zero();
      }
      const float* wk = wt + static_cast<size_t>(ky * d.k + kx) * cout * cin + ci0;
      for (size_t co = 0; co < cout; ++co) {
        V wv[NV];
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) wv[v] = T::template ld<Full>(wk + v * L, m[v]);
#pragma GCC unroll 8
        for (int p = 0; p < P; ++p) {
          const V g = T::bcast(dout + p * cout + co);
#pragma GCC unroll 4
          for (int v = 0; v < NV; ++v) acc[p][v] = T::fma(g, wv[v], acc[p][v]);
        }
        wk += cin;
      }
      const size_t tap = (static_cast<size_t>(ky) * d.iwp + kx) * cin + ci0;
#pragma GCC unroll 8
      for (int p = 0; p < P; ++p) {
        float* dst = dinp + offs[p] + tap;
#pragma GCC unroll 4
        for (int v = 0; v < NV; ++v) {
          const V old = T::template ld<Full>(dst + v * L, m[v]);
          T::template st<Full>(dst + v * L, T::add(old, acc[p][v]), m[v]);
        }
      }
    }
  }
}

template <class T, int P>
inline void res_bwdi_pick(int p, bool full, float* dinp, const float* dout, const int64_t* offs,
                          const float* wt, const ConvDims& d, int ci0, const typename T::M* m,
                          int ky, int kx) {
  if (p == P) {
    if (full) {
      res_bwdi_tile<T, P, true>(dinp, dout, offs, wt, d, ci0, m, ky, kx);
    } else {
      res_bwdi_tile<T, P, false>(dinp, dout, offs, wt, d, ci0, m, ky, kx);
    }
  } else if constexpr (P > 1) {
    res_bwdi_pick<T, P - 1>(p, full, dinp, dout, offs, wt, d, ci0, m, ky, kx);
  }
}

template <class T>
void res_conv_bwd_input_impl(float* dinp, const float* dout, const int64_t* offs,
                             const float* wt, const ConvDims& d, int64_t q0, int64_t q1, int ci0,
                             int ci1) {
  constexpr int NV = ResTile<T>::NV, L = T::L, P = ResTile<T>::P, CB = ResTile<T>::CB;
  const size_t cout = static_cast<size_t>(d.cout);
  for (int c = ci0; c < ci1; c += CB) {
    const int left = ci1 - c;
    typename T::M m[NV];
    for (int v = 0; v < NV; ++v) m[v] = T::mask(left - v * L);
    // Taps outer: one tap's transposed weights (Cout x CB floats) stay in L2 over the pixels.
    for (int ky = 0; ky < d.k; ++ky) {
      for (int kx = 0; kx < d.k; ++kx) {
        for (int64_t q = q0; q < q1; q += P) {
          const int n = static_cast<int>(q1 - q < P ? q1 - q : P);
          res_bwdi_pick<T, P>(n, left >= CB, dinp, dout + static_cast<size_t>(q) * cout,
                              offs + q, wt, d, c, m, ky, kx);
        }
      }
    }
  }
}

// ---- weight gradient ----------------------------------------------------------------------

// dw: row (ky, j0) of the (K, K Cin, Cout) view + co0; x = inp + ky row offset + j0.
template <class T, int C, bool Full>
inline void res_wgrad_tile(float* dw, const float* x, const int64_t* offs, const float* dout,
                           const ConvDims& d, int64_t q0, int64_t q1, int co0,
                           const typename T::M* m) {
  using V = typename T::V;
  constexpr int NV = ResTile<T>::NV, L = T::L;
  const size_t cout = static_cast<size_t>(d.cout);
  V acc[C][NV];
#pragma GCC unroll 8
  for (int c = 0; c < C; ++c) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[c][v] = T::template ld<Full>(dw + c * cout + v * L, m[v]);
  }
  const float* g = dout + static_cast<size_t>(q0) * cout + co0;
  for (int64_t q = q0; q < q1; ++q) {
    V gv[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) gv[v] = T::template ld<Full>(g + v * L, m[v]);
    const float* xq = x + offs[q];
#pragma GCC unroll 8
    for (int c = 0; c < C; ++c) {
      const V xv = T::bcast(xq + c);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[c][v] = T::fma(xv, gv[v], acc[c][v]);
    }
    g += cout;
  }
#pragma GCC unroll 8
  for (int c = 0; c < C; ++c) {
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) T::template st<Full>(dw + c * cout + v * L, acc[c][v], m[v]);
  }
}

template <class T, int C>
inline void res_wgrad_pick(int c, bool full, float* dw, const float* x, const int64_t* offs,
                           const float* dout, const ConvDims& d, int64_t q0, int64_t q1, int co0,
                           const typename T::M* m) {
  if (c == C) {
    if (full) {
      res_wgrad_tile<T, C, true>(dw, x, offs, dout, d, q0, q1, co0, m);
    } else {
      res_wgrad_tile<T, C, false>(dw, x, offs, dout, d, q0, q1, co0, m);
    }
  } else if constexpr (C > 1) {
    res_wgrad_pick<T, C - 1>(c, full, dw, x, offs, dout, d, q0, q1, co0, m);
  }
}

// Pixels per pass: one pass's input runs (pass x K Cin floats, <= kWgradPassFloats = 256 KiB)
// and dout block stay in L2 while every weight-row tile of the pass reuses them (a pass of 256
// pixels of stage 4 spans 1.5 MB of input lines, read from L3 at every tile: measured 40 % of
// peak instead of ~60 %).
inline constexpr int64_t kWgradPassFloats = 65536;

template <class T>
void res_conv_wgrad_impl(float* dw, const float* inp, const int64_t* offs, const float* dout,
                         const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  constexpr int NV = ResTile<T>::NV, L = T::L, C = ResTile<T>::C, CB = ResTile<T>::CB;
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  const int64_t pass = std::clamp<int64_t>(kWgradPassFloats / run, 32, 1024);
  for (int64_t p0 = q0; p0 < q1; p0 += pass) {
    const int64_t p1 = q1 - p0 < pass ? q1 : p0 + pass;
    for (int c = co0; c < co1; c += CB) {
      const int left = co1 - c;
      typename T::M m[NV];
      for (int v = 0; v < NV; ++v) m[v] = T::mask(left - v * L);
      for (int ky = 0; ky < d.k; ++ky) {
        for (int j = 0; j < run; j += C) {
          const int n = run - j < C ? run - j : C;
          res_wgrad_pick<T, C>(n, left >= CB, dw + (static_cast<size_t>(ky) * run + j) * cout + c,
                               inp + ky * rs + j, offs, dout, d, p0, p1, c, m);
        }
      }
    }
  }
}

// ---- BatchNorm (memory-bound loops over channels; the compiler vectorises them) ----------

void res_bn_sums_impl(double* sum, double* ssd, const float* x, const float* mean, int64_t r0,
                      int64_t r1, int c) {
  for (int64_t r = r0; r < r1; ++r) {
    const float* xr = x + static_cast<size_t>(r) * c;
    if (sum) {
      for (int i = 0; i < c; ++i) sum[i] += xr[i];
    }
    if (ssd) {
      for (int i = 0; i < c; ++i) {
        const double e = static_cast<double>(xr[i]) - mean[i];
        ssd[i] += e * e;
      }
    }
  }
}

void res_bn_apply_impl(float* y, const float* x, const float* scale, const float* shift,
                       const float* res, bool relu, int64_t r0, int64_t r1, int c) {
  for (int64_t r = r0; r < r1; ++r) {
    const size_t o = static_cast<size_t>(r) * c;
    for (int i = 0; i < c; ++i) {
      float v = x[o + i] * scale[i] + shift[i];
      if (res) v += res[o + i];
      if (relu) v = v > 0.0f ? v : 0.0f;
      y[o + i] = v;
    }
  }
}

// The per-row loops take restrict-qualified pointers (or ivdep) and hoist the relu / dres choices
// out of them, so the compiler vectorises across channels (each channel's sums still run over
// the rows in order: the same doubles as a scalar loop).
template <bool Relu, bool Dres>
void res_bn_bwd_sums_rows(double* __restrict sdz, double* __restrict sdzx, float* dres,
                          const float* dy, const float* __restrict y, const float* __restrict x,
                          const double* __restrict mean, int64_t r0, int64_t r1, int c) {
  // dres may be dy itself (the network writes the residual's gradient in place): element i is
  // read before it is written and no other element is, so there is no loop-carried dependence.
  for (int64_t r = r0; r < r1; ++r) {
    const size_t o = static_cast<size_t>(r) * c;
#pragma GCC ivdep
    for (int i = 0; i < c; ++i) {
      float dz = dy[o + i];
      if constexpr (Relu) {
        // dz = y > 0 ? dz : +0 as a bit mask (a float select is "control flow" to GCC 12's
        // vectoriser).
        uint32_t b;
        __builtin_memcpy(&b, &dz, 4);
        b &= 0u - static_cast<uint32_t>(y[o + i] > 0.0f);
        __builtin_memcpy(&dz, &b, 4);
      }
      if constexpr (Dres) dres[o + i] = dz;
      sdz[i] += dz;
      sdzx[i] += static_cast<double>(dz) * (static_cast<double>(x[o + i]) - mean[i]);
    }
  }
}

void res_bn_bwd_sums_impl(double* sdz, double* sdzx, float* dres, const float* dy,
                          const float* y, const float* x, const float* mean, bool relu,
                          int64_t r0, int64_t r1, int c) {
  // mean as doubles (the exact values of the floats), in chunks of 512 channels.
  constexpr int kC = 512;
  double md[kC];
  for (int c0 = 0; c0 < c; c0 += kC) {
    const int cc = c - c0 < kC ? c - c0 : kC;
    for (int i = 0; i < cc; ++i) md[i] = mean[c0 + i];
    // Rows of the channel slice [c0, c0 + cc): row stride c, so offset the pointers by c0 and
    // walk rows with the full stride.
    for (int64_t r = r0; r < r1; ++r) {
      const size_t o = static_cast<size_t>(r) * c + c0;
      float* dr = dres ? dres + o : nullptr;
      if (relu) {
        if (dr) {
          res_bn_bwd_sums_rows<true, true>(sdz + c0, sdzx + c0, dr, dy + o, y + o, x + o, md, 0, 1, cc);
        } else {
          res_bn_bwd_sums_rows<true, false>(sdz + c0, sdzx + c0, dr, dy + o, y + o, x + o, md, 0, 1, cc);
        }
      } else if (dr) {
        res_bn_bwd_sums_rows<false, true>(sdz + c0, sdzx + c0, dr, dy + o, y + o, x + o, md, 0, 1, cc);
      } else {
        res_bn_bwd_sums_rows<false, false>(sdz + c0, sdzx + c0, dr, dy + o, y + o, x + o, md, 0, 1, cc);
      }
    }
  }
}

template <bool Relu>
void res_bn_bwd_apply_rows(float* __restrict dx, const float* __restrict dy,
                           const float* __restrict y, const float* __restrict x,
                           const float* __restrict mean, const float* __restrict a,
                           const float* __restrict b, const float* __restrict c0, int64_t r0,
                           int64_t r1, int c) {
  for (int64_t r = r0; r < r1; ++r) {
    const size_t o = static_cast<size_t>(r) * c;
    for (int i = 0; i < c; ++i) {
      float dz = dy[o + i];
      if constexpr (Relu) {
        uint32_t bits;  // dz = y > 0 ? dz : +0 (as res_bn_bwd_sums_rows)
        __builtin_memcpy(&bits, &dz, 4);
        bits &= 0u - static_cast<uint32_t>(y[o + i] > 0.0f);
        __builtin_memcpy(&dz, &bits, 4);
      }
      dx[o + i] = a[i] * dz + b[i] * (x[o + i] - mean[i]) + c0[i];
    }
  }
}

void res_bn_bwd_apply_impl(float* dx, const float* dy, const float* y, const float* x,
                           const float* mean, const float* a, const float* b, const float* c0,
                           bool relu, int64_t r0, int64_t r1, int c) {
  if (relu) {
    res_bn_bwd_apply_rows<true>(dx, dy, y, x, mean, a, b, c0, r0, r1, c);
  } else {
    res_bn_bwd_apply_rows<false>(dx, dy, y, x, mean, a, b, c0, r0, r1, c);
  }
}

template <class T>
void fill_res_simd(ResTable& t, Isa isa) {
  t.isa = isa;
  t.conv_fwd = res_conv_fwd_impl<T>;
  t.conv_bwd_input = res_conv_bwd_input_impl<T>;
  t.conv_wgrad = res_conv_wgrad_impl<T>;
  t.bn_sums = res_bn_sums_impl;
  t.bn_apply = res_bn_apply_impl;
  t.bn_bwd_sums = res_bn_bwd_sums_impl;
  t.bn_bwd_apply = res_bn_bwd_apply_impl;
}

}  // namespace
}  // namespace hands::kernels
