// Winograd F(m x m, 3 x 3) microkernels written once over the vector traits T of simd_impl.hpp
// and instantiated by avx2.cpp and avx512.cpp (see the table entries in isa_table.hpp and the
// matrices in winograd.hpp). Vectors run over channels (channels-last), so every transform is
// the same add / FMA sequence on L channels at once and the layout change (pixels -> tiles in the
// transformed domain, xi-major) happens in the transform's loads and stores. The products in the
// transformed domain are alpha^2 independent (tiles x Cin) . (Cin x Cout) GEMMs on the register
// tiles of the direct kernels (P tiles x 2 vectors of output channels; C input channels x 2
// vectors for the weight gradient).
//
// Include after simd_impl.hpp (and the traits); everything is in an anonymous namespace.
#pragma once
#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {
namespace {

// The 1-D transforms of winograd.hpp's matrices: bt (alpha -> alpha, in place) = B^T x;
// at (alpha -> m) = A^T x; am (m -> alpha) = A y (the adjoint of at, for the weight gradient).
template <class T>
struct WinoF2 {
  using V = typename T::V;
  static constexpr int m = 2, a = 4;
  static void bt(V* x) {
    const V y0 = T::sub(x[0], x[2]), y1 = T::add(x[1], x[2]);
    const V y2 = T::sub(x[2], x[1]), y3 = T::sub(x[1], x[3]);
    x[0] = y0;
    x[1] = y1;
    x[2] = y2;
    x[3] = y3;
  }
  static void at(const V* x, V* o) {
    o[0] = T::add(T::add(x[0], x[1]), x[2]);
    o[1] = T::sub(T::sub(x[1], x[2]), x[3]);
  }
  static void am(const V* y, V* w) {
    w[0] = y[0];
    w[1] = T::add(y[0], y[1]);
    w[2] = T::sub(y[0], y[1]);
    w[3] = T::sub(T::zero(), y[1]);
  }
};

template <class T>
struct WinoF4 {
  using V = typename T::V;
  static constexpr int m = 4, a = 6;
  static void bt(V* x) {
    const V four = T::set1(4.0f), m4 = T::set1(-4.0f), m5 = T::set1(-5.0f);
    const V y0 = T::fma(four, x[0], T::fma(m5, x[2], x[4]));
    const V p = T::fma(m4, x[2], x[4]), q = T::fma(m4, x[1], x[3]);
    const V c = T::sub(x[4], x[2]), e0 = T::sub(x[3], x[1]), e = T::add(e0, e0);
    const V y5 = T::fma(four, x[1], T::fma(m5, x[3], x[5]));
    x[0] = y0;
    x[1] = T::add(p, q);
    x[2] = T::sub(p, q);
    x[3] = T::add(c, e);
    x[4] = T::sub(c, e);
    x[5] = y5;
  }
  static void at(const V* x, V* o) {
    const V s12 = T::add(x[1], x[2]), d12 = T::sub(x[1], x[2]);
    const V s34 = T::add(x[3], x[4]), d34 = T::sub(x[3], x[4]);
    o[0] = T::add(T::add(x[0], s12), s34);
    o[1] = T::fma(T::set1(2.0f), d34, d12);
    o[2] = T::fma(T::set1(4.0f), s34, s12);
    o[3] = T::add(T::fma(T::set1(8.0f), d34, d12), x[5]);
  }
  static void am(const V* y, V* w) {
    const V e = T::add(y[0], y[2]), o = T::add(y[1], y[3]);
    const V e2 = T::fma(T::set1(4.0f), y[2], y[0]);
    const V o2 = T::fma(T::set1(8.0f), y[3], T::add(y[1], y[1]));
    w[0] = y[0];
    w[1] = T::add(e, o);
    w[2] = T::sub(e, o);
    w[3] = T::add(e2, o2);
    w[4] = T::sub(e2, o2);
    w[5] = y[3];
  }
};

// The input transform of one alpha x alpha tile from (y0, x0) of an (h, w) image on L channels:
// ld(p, q) loads the tile's pixel (y0 + p, x0 + q) (called only inside the image; outside reads
// as zero), st(xi, v) stores (B^T d B)[xi].
// The fp32 and the bf16 kernels share it with their own loads and stores.
template <class T, class F, class Ld, class St>
inline void wino_input_transform(int h, int w, int y0, int x0, Ld ld, St st) {
  using V = typename T::V;
  constexpr int a = F::a;
  V x[a][a];
  if (y0 >= 0 && x0 >= 0 && y0 + a <= h && x0 + a <= w) {
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) {
#pragma GCC unroll 8
      for (int q = 0; q < a; ++q) x[p][q] = ld(p, q);
    }
  } else {
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) {
      const int y = y0 + p;
#pragma GCC unroll 8
      for (int q = 0; q < a; ++q) {
        const int xx = x0 + q;
        x[p][q] = y >= 0 && y < h && xx >= 0 && xx < w ? ld(p, q) : T::zero();
      }
    }
  }
#pragma GCC unroll 8
  for (int q = 0; q < a; ++q) {
    V col[a];
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) col[p] = x[p][q];
    F::bt(col);
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) x[p][q] = col[p];
  }
#pragma GCC unroll 8
  for (int p = 0; p < a; ++p) {
    F::bt(x[p]);
#pragma GCC unroll 8
    for (int q = 0; q < a; ++q) st(p * a + q, x[p][q]);
  }
}

// The output transform of one tile on L channels: ld(xi) loads M[xi]; the outputs (i, j) inside
// (oh, ow) from (oy0, ox0) are st(i, j, [relu]((A^T M A)[i][j] + b)).
template <class T, class F, class Ld, class St>
inline void wino_output_transform(int oh, int ow, int oy0, int ox0, typename T::V b, bool relu,
                                  Ld ld, St st) {
  using V = typename T::V;
  constexpr int a = F::a, m = F::m;
  V t[m][a];
#pragma GCC unroll 8
  for (int q = 0; q < a; ++q) {
    V col[a], o[m];
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) col[p] = ld(p * a + q);
    F::at(col, o);
#pragma GCC unroll 8
    for (int i = 0; i < m; ++i) t[i][q] = o[i];
  }
#pragma GCC unroll 8
  for (int i = 0; i < m; ++i) {
    if (oy0 + i >= oh) break;
    V o[m];
    F::at(t[i], o);
#pragma GCC unroll 8
    for (int j = 0; j < m; ++j) {
      if (ox0 + j >= ow) break;
      V r = T::add(o[j], b);
      if (relu) r = T::max(r, T::zero());
      st(i, j, r);
    }
  }
}

// One input tile, channels [c0, c0 + L): v[xi * xs] = (B^T d B)[xi] for the alpha x alpha pixels
// of img (h, w, c) from (y0, x0) (zero outside the image).
template <class T, class F, bool Full>
inline void wino_input_tile(float* v, size_t xs, const float* img, int h, int w, int c, int y0,
                            int x0, typename T::M mk) {
  const float* base = img + (static_cast<ptrdiff_t>(y0) * w + x0) * c;
  const ptrdiff_t rs = static_cast<ptrdiff_t>(w) * c;
  wino_input_transform<T, F>(
      h, w, y0, x0, [&](int p, int q) { return T::template ld<Full>(base + p * rs + q * c, mk); },
      [&](int xi, typename T::V x) { T::template st<Full>(v + xi * xs, x, mk); });
}

// One output tile, channels [c0, c0 + L): out pixels (oy0 + i, ox0 + j) inside (oh, ow) of
// out (oh, ow, c) = [relu]((A^T M A)[i][j] + bias), M[xi] at mb[xi * xs].
template <class T, class F, bool Full>
inline void wino_output_tile(float* out, int oh, int ow, int c, int oy0, int ox0, const float* mb,
                             size_t xs, const float* bias, bool relu, typename T::M mk) {
  const typename T::V b = bias ? T::template ld<Full>(bias, mk) : T::zero();
  float* base = out + (static_cast<size_t>(oy0) * ow + ox0) * c;
  wino_output_transform<T, F>(
      oh, ow, oy0, ox0, b, relu,
      [&](int xi) { return T::template ld<Full>(mb + xi * xs, mk); },
      [&](int i, int j, typename T::V r) {
        T::template st<Full>(base + (static_cast<size_t>(i) * ow + j) * c, r, mk);
      });
}

// One output-gradient tile, channels [c0, c0 + L): wb[xi * xs] = (A dY A^T)[xi] for the m x m
// pixels of dout (oh, ow, c) from (oy0, ox0) (zero outside).
template <class T, class F, bool Full>
inline void wino_dout_tile(float* wb, size_t xs, const float* dout, int oh, int ow, int c,
                           int oy0, int ox0, typename T::M mk) {
  using V = typename T::V;
  constexpr int a = F::a, m = F::m;
  V y[m][m];
#pragma GCC unroll 8
  for (int i = 0; i < m; ++i) {
#pragma GCC unroll 8
    for (int j = 0; j < m; ++j) {
      y[i][j] = oy0 + i < oh && ox0 + j < ow
                    ? T::template ld<Full>(dout + (static_cast<size_t>(oy0 + i) * ow + ox0 + j) * c, mk)
                    : T::zero();
    }
  }
  V t[a][m];
#pragma GCC unroll 8
  for (int j = 0; j < m; ++j) {
    V col[m], o[a];
#pragma GCC unroll 8
    for (int i = 0; i < m; ++i) col[i] = y[i][j];
    F::am(col, o);
#pragma GCC unroll 8
    for (int p = 0; p < a; ++p) t[p][j] = o[p];
  }
#pragma GCC unroll 8
  for (int p = 0; p < a; ++p) {
    V o[a];
    F::am(t[p], o);
#pragma GCC unroll 8
    for (int q = 0; q < a; ++q) T::template st<Full>(wb + (p * a + q) * xs, o[q], mk);
  }
}

// ---- transformed-domain GEMMs ------------------------------------------------------------------

// mo (P tiles, cout)[:, oc0 .. oc0 + 2L) = vi (P tiles, cin) . u (cin, cout).
template <class T, int P, bool Full>
inline void wino_gemm_tile(float* mo, const float* vi, const float* u, int cin, int cout,
                           typename T::M m0, typename T::M m1) {
  using V = typename T::V;
  constexpr int L = T::L;
  V acc0[P], acc1[P];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    acc0[p] = T::zero();
    acc1[p] = T::zero();
  }
  const float* uk = u;
  for (int ci = 0; ci < cin; ++ci) {
    const V w0 = T::template ld<Full>(uk, m0);
    const V w1 = T::template ld<Full>(uk + L, m1);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      const V xv = T::bcast(vi + p * cin + ci);
      acc0[p] = T::fma(xv, w0, acc0[p]);
      acc1[p] = T::fma(xv, w1, acc1[p]);
    }
    uk += cout;
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p) {
    T::template st<Full>(mo + p * cout, acc0[p], m0);
    T::template st<Full>(mo + p * cout + L, acc1[p], m1);
  }
}

template <class T, int P>
inline void wino_gemm_pick(int p, bool full, float* mo, const float* vi, const float* u, int cin,
                           int cout, typename T::M m0, typename T::M m1) {
  if (p == P) {
    if (full) {
      wino_gemm_tile<T, P, true>(mo, vi, u, cin, cout, m0, m1);
    } else {
      wino_gemm_tile<T, P, false>(mo, vi, u, cin, cout, m0, m1);
    }
  } else if constexpr (P > 1) {
    wino_gemm_pick<T, P - 1>(p, full, mo, vi, u, cin, cout, m0, m1);
  }
}

// s (C, cout)[:, oc0 .. oc0 + 2L) += sum over nt tiles of vi (nt, cin)[:, c0 .. c0 + C]^T .
// wi (nt, cout), tiles in order.
template <class T, int C, bool Full>
inline void wino_wgrad_tile(float* s, const float* vi, const float* wi, int nt, int cin, int cout,
                            typename T::M m0, typename T::M m1) {
  using V = typename T::V;
  constexpr int L = T::L;
  V a0[C], a1[C];
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    a0[c] = T::template ld<Full>(s + c * cout, m0);
    a1[c] = T::template ld<Full>(s + c * cout + L, m1);
  }
  for (int t = 0; t < nt; ++t) {
    const V g0 = T::template ld<Full>(wi + t * cout, m0);
    const V g1 = T::template ld<Full>(wi + t * cout + L, m1);
#pragma GCC unroll 16
    for (int c = 0; c < C; ++c) {
      const V xv = T::bcast(vi + t * cin + c);
      a0[c] = T::fma(xv, g0, a0[c]);
      a1[c] = T::fma(xv, g1, a1[c]);
    }
  }
#pragma GCC unroll 16
  for (int c = 0; c < C; ++c) {
    T::template st<Full>(s + c * cout, a0[c], m0);
    T::template st<Full>(s + c * cout + L, a1[c], m1);
  }
}

template <class T, int C>
inline void wino_wgrad_pick(int c, bool full, float* s, const float* vi, const float* wi, int nt,
                            int cin, int cout, typename T::M m0, typename T::M m1) {
  if (c == C) {
    if (full) {
      wino_wgrad_tile<T, C, true>(s, vi, wi, nt, cin, cout, m0, m1);
    } else {
      wino_wgrad_tile<T, C, false>(s, vi, wi, nt, cin, cout, m0, m1);
    }
  } else if constexpr (C > 1) {
    wino_wgrad_pick<T, C - 1>(c, full, s, vi, wi, nt, cin, cout, m0, m1);
  }
}

// Input transforms of tiles [0, nt) of the band starting at tile row ty0: vb (A2, nt, cin).
template <class T, class F>
void wino_input_band(float* vb, const float* in, int ih, int iw, int cin, int pad, int ty0,
                     int ntx, int nt) {
  constexpr int L = T::L, m = F::m;
  const size_t xs = static_cast<size_t>(nt) * cin;
  for (int t = 0; t < nt; ++t) {
    const int y0 = (ty0 + t / ntx) * m - pad, x0 = (t % ntx) * m - pad;
    for (int c0 = 0; c0 < cin; c0 += L) {
      float* v = vb + static_cast<size_t>(t) * cin + c0;
      if (cin - c0 >= L) {
        wino_input_tile<T, F, true>(v, xs, in + c0, ih, iw, cin, y0, x0, T::mask(L));
      } else {
        wino_input_tile<T, F, false>(v, xs, in + c0, ih, iw, cin, y0, x0, T::mask(cin - c0));
      }
    }
  }
}

// The tiles of rows [ty0, ty1) in balanced groups of at most min(kWinoGroup, P) tiles: input
// transform of the group -> (A2, G, Cin), alpha^2 GEMMs of one register block each ->
// (A2, G, Cout), output transform (+ bias, ReLU) straight into the image.
template <class T, class F>
void wino_fwd_impl(float* out, const float* in, const float* u, const float* bias,
                   const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch) {
  constexpr int L = T::L, m = F::m, a = F::a, A2 = a * a;
  constexpr int G = kWinoGroup < T::kConvP ? kWinoGroup : T::kConvP;
  const int cin = d.cin, cout = d.cout;
  const int ntx = (d.ow + m - 1) / m, nt = (ty1 - ty0) * ntx;
  const int ng = (nt + G - 1) / G;
  for (int g = 0; g < ng; ++g) {
    const int t0 = g * nt / ng, t1 = (g + 1) * nt / ng, n = t1 - t0;
    float* vb = scratch;
    float* mb = scratch + static_cast<size_t>(A2) * n * cin;
    const size_t vxs = static_cast<size_t>(n) * cin, mxs = static_cast<size_t>(n) * cout;
    for (int t = t0; t < t1; ++t) {
      const int y0 = (ty0 + t / ntx) * m - pad, x0 = (t % ntx) * m - pad;
      for (int c0 = 0; c0 < cin; c0 += L) {
        float* v = vb + static_cast<size_t>(t - t0) * cin + c0;
        if (cin - c0 >= L) {
          wino_input_tile<T, F, true>(v, vxs, in + c0, d.ih, d.iw, cin, y0, x0, T::mask(L));
        } else {
          wino_input_tile<T, F, false>(v, vxs, in + c0, d.ih, d.iw, cin, y0, x0, T::mask(cin - c0));
        }
      }
    }
    for (int xi = 0; xi < A2; ++xi) {
      const float* ux = u + static_cast<size_t>(xi) * cin * cout;
      for (int oc0 = 0; oc0 < cout; oc0 += 2 * L) {
        const int left = cout - oc0;
        wino_gemm_pick<T, G>(n, left >= 2 * L, mb + xi * mxs + oc0, vb + xi * vxs, ux + oc0, cin,
                             cout, T::mask(left), T::mask(left - L));
      }
    }
    for (int t = t0; t < t1; ++t) {
      const int oy0 = (ty0 + t / ntx) * m, ox0 = (t % ntx) * m;
      for (int c0 = 0; c0 < cout; c0 += L) {
        const float* mt = mb + static_cast<size_t>(t - t0) * cout + c0;
        const float* bc = bias ? bias + c0 : nullptr;
        if (cout - c0 >= L) {
          wino_output_tile<T, F, true>(out + c0, d.oh, d.ow, cout, oy0, ox0, mt, mxs, bc, relu,
                                       T::mask(L));
        } else {
          wino_output_tile<T, F, false>(out + c0, d.oh, d.ow, cout, oy0, ox0, mt, mxs, bc, relu,
                                        T::mask(cout - c0));
        }
      }
    }
  }
}

template <class T, class F>
void wino_wgrad_impl(float* s, float* db, const float* in, const float* dout,
                     const Conv3x3Dims& d, float* scratch) {
  using V = typename T::V;
  constexpr int L = T::L, m = F::m, a = F::a, A2 = a * a, CMAX = T::kWgradC;
  const int cin = d.cin, cout = d.cout;
  const int ntx = (d.ow + m - 1) / m, nty = (d.oh + m - 1) / m;
  const int ncb = (cin + CMAX - 1) / CMAX;
  for (int ty0 = 0; ty0 < nty; ty0 += kWinoWgradBand) {
    const int ty1 = ty0 + kWinoWgradBand < nty ? ty0 + kWinoWgradBand : nty;
    const int nt = (ty1 - ty0) * ntx;
    float* vb = scratch;
    float* wb = scratch + static_cast<size_t>(A2) * nt * cin;
    wino_input_band<T, F>(vb, in, d.ih, d.iw, cin, 0, ty0, ntx, nt);
    const size_t xs = static_cast<size_t>(nt) * cout;
    for (int t = 0; t < nt; ++t) {
      const int oy0 = (ty0 + t / ntx) * m, ox0 = (t % ntx) * m;
      for (int c0 = 0; c0 < cout; c0 += L) {
        float* w = wb + static_cast<size_t>(t) * cout + c0;
        if (cout - c0 >= L) {
          wino_dout_tile<T, F, true>(w, xs, dout + c0, d.oh, d.ow, cout, oy0, ox0, T::mask(L));
        } else {
          wino_dout_tile<T, F, false>(w, xs, dout + c0, d.oh, d.ow, cout, oy0, ox0,
                                      T::mask(cout - c0));
        }
      }
    }
    for (int xi = 0; xi < A2; ++xi) {
      const float* vx = vb + static_cast<size_t>(xi) * nt * cin;
      const float* wx = wb + static_cast<size_t>(xi) * nt * cout;
      float* sx = s + static_cast<size_t>(xi) * cin * cout;
      for (int blk = 0; blk < ncb; ++blk) {
        const int c0 = blk * cin / ncb, c1 = (blk + 1) * cin / ncb;
        for (int oc0 = 0; oc0 < cout; oc0 += 2 * L) {
          const int left = cout - oc0;
          wino_wgrad_pick<T, CMAX>(c1 - c0, left >= 2 * L, sx + static_cast<size_t>(c0) * cout + oc0,
                                   vx + c0, wx + oc0, nt, cin, cout, T::mask(left),
                                   T::mask(left - L));
        }
      }
    }
  }
  if (db) {
    for (int oc0 = 0; oc0 < cout; oc0 += L) {
      const auto mk = T::mask(cout - oc0);
      V s0 = T::zero(), s1 = T::zero();
      const size_t npix = static_cast<size_t>(d.oh) * d.ow;
      size_t i = 0;
      for (; i + 1 < npix; i += 2) {
        s0 = T::add(s0, T::template ld<false>(dout + i * cout + oc0, mk));
        s1 = T::add(s1, T::template ld<false>(dout + (i + 1) * cout + oc0, mk));
      }
      if (i < npix) s0 = T::add(s0, T::template ld<false>(dout + i * cout + oc0, mk));
      T::template st<false>(db + oc0, T::add(T::template ld<false>(db + oc0, mk), T::add(s0, s1)),
                            mk);
    }
  }
}

}  // namespace
}  // namespace hands::kernels
