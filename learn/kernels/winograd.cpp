// Winograd F(m x m, 3 x 3) convolutions (m = 2, 4; winograd.hpp): the algorithm choice
// (HANDS_CONV), the threaded drivers behind conv3x3_forward / _backward_input /
// _backward_weight, the weight transforms, and the scalar reference twins of the table entries.
//
// Forward: u = G w G^T once per call (fp64, rounded once), then per (image, tile row) task the
// table's kernel transforms the input tiles, runs the alpha^2 GEMMs and transforms back.
// Input gradient: the same kernel on dout zero-padded by 2 with the flipped, transposed weights
// (the direct driver's identity). Weight gradient: per fixed chunk of kWinoWgradChunk samples the
// kernel accumulates S = sum (B^T x B) (.) (A dY A^T) in the transformed domain; the chunks' S
// are summed in chunk order and mapped back once, dw += G^T S G (fp64), so the result does not
// depend on the thread count.
#include "learn/kernels/winograd.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "core/error.hpp"
#include "learn/kernels/bf16_scalar.hpp"
#include "learn/kernels/driver_util.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::kernels {

// ---- algorithm choice ---------------------------------------------------------------------------

const char* conv_algo_name(ConvAlgo a) {
  switch (a) {
    case ConvAlgo::direct:
      return "direct";
    case ConvAlgo::winograd2:
      return "winograd2";
    case ConvAlgo::winograd4:
      return "winograd4";
  }
  return "?";
}

ConvAlgo parse_conv_algo(const char* name, const char* what) {
  const std::string s = name;
  if (s == "direct") return ConvAlgo::direct;
  if (s == "winograd" || s == "winograd4") return ConvAlgo::winograd4;
  if (s == "winograd2") return ConvAlgo::winograd2;
  throw Error(std::string(what) + ": unknown convolution algorithm '" + s +
              "' (expected direct, winograd, winograd2 or winograd4)");
}

namespace {

// fp32: HANDS_CONV, default F(4x4) (measured 1.2-1.4x faster fp32 updates; README, Winograd).
// bf16: HANDS_CONV_BF16, default direct (README, "bf16 Winograd").
std::atomic<int>& algo_state(Precision p) {
  static std::atomic<int> fp32{[] {
    const char* env = std::getenv("HANDS_CONV");
    return static_cast<int>(env && *env ? parse_conv_algo(env) : ConvAlgo::winograd4);
  }()};
  static std::atomic<int> bf16{[] {
    const char* env = std::getenv("HANDS_CONV_BF16");
    return static_cast<int>(env && *env ? parse_conv_algo(env, "HANDS_CONV_BF16") : ConvAlgo::direct);
  }()};
  return p == Precision::bf16 ? bf16 : fp32;
}

}  // namespace

ConvAlgo conv_algo(Precision p) {
  return static_cast<ConvAlgo>(algo_state(p).load(std::memory_order_relaxed));
}

void set_conv_algo(ConvAlgo a, Precision p) {
  algo_state(p).store(static_cast<int>(a), std::memory_order_relaxed);
}

bool uses_winograd(ConvAlgo a, const Conv3x3Dims& d, Precision p, ConvOp op) {
  // bf16: the forward and the input gradient; its weight gradient stays direct.
  return a != ConvAlgo::direct && d.stride == 1 &&
         (p == Precision::fp32 || op != ConvOp::backward_weight);
}

// ---- FLOP counts --------------------------------------------------------------------------------

namespace {

template <class M, int R, int C>
constexpr int nonzeros(const M (&m)[R][C]) {
  int n = 0;
  for (int i = 0; i < R; ++i) {
    for (int j = 0; j < C; ++j) n += m[i][j] != 0;
  }
  return n;
}

// Per image: F(m x m) on an (oh, ow) output from (cin, cout) channels.
template <class F>
double wino_flops(int oh, int ow, int cin, int cout) {
  constexpr int m = F::m, a = F::a;
  const double tiles = static_cast<double>((oh + m - 1) / m) * ((ow + m - 1) / m);
  // B^T d B: two passes of a columns (rows) through B^T's nonzeros.
  const double input_t = 2.0 * 2 * nonzeros(F::BT) * a;
  // A^T M A (forward, input gradient) and A dY A^T (weight gradient): a then m columns (rows)
  // through A^T's nonzeros.
  const double output_t = 2.0 * nonzeros(F::AT) * (a + m);
  const double gemm = 2.0 * a * a * cin * cout;
  return tiles * (gemm + input_t * cin + output_t * cout);
}

}  // namespace

double conv3x3_flops(const Conv3x3Dims& d, int batch, ConvOp op, ConvAlgo a, Precision p) {
  if (!uses_winograd(a, d, p, op)) return 2.0 * 9 * d.cin * d.cout * d.oh * d.ow * batch;
  // The input gradient runs the forward kernel on dout padded by 2: an (ih, iw) output from
  // cout channels to cin.
  const bool din = op == ConvOp::backward_input;
  const int oh = din ? d.ih : d.oh, ow = din ? d.iw : d.ow;
  const int ci = din ? d.cout : d.cin, co = din ? d.cin : d.cout;
  const double per = a == ConvAlgo::winograd2 ? wino_flops<wino::F2>(oh, ow, ci, co)
                                              : wino_flops<wino::F4>(oh, ow, ci, co);
  return per * batch;
}

// ---- scalar reference twins ---------------------------------------------------------------------

namespace {

// The matrices' entries as the fp32 kernels use them.
template <class F>
struct Mat {
  static constexpr int m = F::m, a = F::a;
  float bt[a][a], at[m][a];
  Mat() {
    for (int i = 0; i < a; ++i) {
      for (int j = 0; j < a; ++j) bt[i][j] = static_cast<float>(F::BT[i][j]);
    }
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < a; ++j) at[i][j] = static_cast<float>(F::AT[i][j]);
    }
  }
};

// v[xi * vs] = (B^T d B)[xi] of the alpha x alpha tile of channel c of img (h, w, C) at (y0, x0).
inline float pixel(float x) { return x; }
inline float pixel(uint16_t x) { return bf16s::value(x); }

template <class F, class In>
void ref_input_tile(float* v, size_t vs, const Mat<F>& mt, const In* img, int h, int w, int nc,
                    int c, int y0, int x0) {
  constexpr int a = F::a;
  float dt[a][a], tmp[a][a];
  for (int p = 0; p < a; ++p) {
    for (int q = 0; q < a; ++q) {
      const int y = y0 + p, x = x0 + q;
      dt[p][q] = y >= 0 && y < h && x >= 0 && x < w
                     ? pixel(img[(static_cast<size_t>(y) * w + x) * nc + c])
                     : 0.0f;
    }
  }
  for (int i = 0; i < a; ++i) {
    for (int q = 0; q < a; ++q) {
      float s = 0.0f;
      for (int p = 0; p < a; ++p) s += mt.bt[i][p] * dt[p][q];
      tmp[i][q] = s;
    }
  }
  for (int i = 0; i < a; ++i) {
    for (int j = 0; j < a; ++j) {
      float s = 0.0f;
      for (int q = 0; q < a; ++q) s += tmp[i][q] * mt.bt[j][q];
      v[(i * a + j) * vs] = s;
    }
  }
}

// body(v, ty, tx) for each tile of rows [ty0, ty1) of in (IH, IW, Cin) padded by `pad`, v (A2,
// Cin) its transformed input (fp32).
template <class F, class In, class Body>
void ref_over_tiles(const In* in, const Mat<F>& mt, const Conv3x3Dims& d, int pad, int ty0,
                    int ty1, Body body) {
  constexpr int m = F::m, a = F::a;
  const int ntx = (d.ow + m - 1) / m;
  std::vector<float> v(static_cast<size_t>(a) * a * d.cin);
  for (int ty = ty0; ty < ty1; ++ty) {
    for (int tx = 0; tx < ntx; ++tx) {
      for (int ci = 0; ci < d.cin; ++ci) {
        ref_input_tile<F>(v.data() + ci, static_cast<size_t>(d.cin), mt, in, d.ih, d.iw, d.cin, ci,
                          ty * m - pad, tx * m - pad);
      }
      body(v, ty, tx);
    }
  }
}

// out pixels of tile (ty, tx) inside (oh, ow) = [relu]((A^T M A) + bias), M = mm (A2, Cout);
// a bf16 out (uint16_t) is rounded once, at the store.
template <class F, class Out>
void ref_output_tile(Out* out, const float* mm, const Mat<F>& mt, const Conv3x3Dims& d, int ty,
                     int tx, const float* bias, bool relu) {
  constexpr int m = F::m, a = F::a;
  for (int co = 0; co < d.cout; ++co) {
    float tmp[m][a];
    for (int i = 0; i < m; ++i) {
      for (int q = 0; q < a; ++q) {
        float s = 0.0f;
        for (int p = 0; p < a; ++p) s += mt.at[i][p] * mm[static_cast<size_t>(p * a + q) * d.cout + co];
        tmp[i][q] = s;
      }
    }
    for (int i = 0; i < m; ++i) {
      const int oy = ty * m + i;
      if (oy >= d.oh) break;
      for (int j = 0; j < m; ++j) {
        const int ox = tx * m + j;
        if (ox >= d.ow) break;
        float s = 0.0f;
        for (int q = 0; q < a; ++q) s += tmp[i][q] * mt.at[j][q];
        s += bias ? bias[co] : 0.0f;
        if (relu && !(s > 0.0f)) s = 0.0f;
        const size_t at = (static_cast<size_t>(oy) * d.ow + ox) * d.cout + co;
        if constexpr (std::is_same_v<Out, float>) {
          out[at] = s;
        } else {
          out[at] = bf16s::bits(s);
        }
      }
    }
  }
}

template <class F>
void wino_fwd_ref(float* out, const float* in, const float* u, const float* bias,
                  const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float*) {
  constexpr int a = F::a, A2 = a * a;
  static const Mat<F> mt;
  std::vector<float> mm(static_cast<size_t>(A2) * d.cout);
  ref_over_tiles<F>(in, mt, d, pad, ty0, ty1, [&](const std::vector<float>& v, int ty, int tx) {
    for (int xi = 0; xi < A2; ++xi) {
      for (int co = 0; co < d.cout; ++co) {
        float s = 0.0f;
        for (int ci = 0; ci < d.cin; ++ci) {
          s += v[static_cast<size_t>(xi) * d.cin + ci] *
               u[(static_cast<size_t>(xi) * d.cin + ci) * d.cout + co];
        }
        mm[static_cast<size_t>(xi) * d.cout + co] = s;
      }
    }
    ref_output_tile<F>(out, mm.data(), mt, d, ty, tx, bias, relu);
  });
}

template <class F>
void wino_wgrad_ref(float* s, float* db, const float* in, const float* dout,
                    const Conv3x3Dims& d, float*) {
  constexpr int m = F::m, a = F::a, A2 = a * a;
  static const Mat<F> mt;
  const int ntx = (d.ow + m - 1) / m, nty = (d.oh + m - 1) / m;
  std::vector<float> v(static_cast<size_t>(A2) * d.cin), g(static_cast<size_t>(A2) * d.cout);
  for (int ty = 0; ty < nty; ++ty) {
    for (int tx = 0; tx < ntx; ++tx) {
      for (int ci = 0; ci < d.cin; ++ci) {
        ref_input_tile<F>(v.data() + ci, static_cast<size_t>(d.cin), mt, in, d.ih, d.iw, d.cin, ci,
                          ty * m, tx * m);
      }
      for (int co = 0; co < d.cout; ++co) {
        float y[m][m], tmp[a][m];
        for (int i = 0; i < m; ++i) {
          for (int j = 0; j < m; ++j) {
            const int oy = ty * m + i, ox = tx * m + j;
            y[i][j] = oy < d.oh && ox < d.ow ? dout[(static_cast<size_t>(oy) * d.ow + ox) * d.cout + co]
                                             : 0.0f;
          }
        }
        // (A dY A^T)[p][q] with A[p][i] = A^T[i][p].
        for (int p = 0; p < a; ++p) {
          for (int j = 0; j < m; ++j) {
            float acc = 0.0f;
            for (int i = 0; i < m; ++i) acc += mt.at[i][p] * y[i][j];
            tmp[p][j] = acc;
          }
        }
        for (int p = 0; p < a; ++p) {
          for (int q = 0; q < a; ++q) {
            float acc = 0.0f;
            for (int j = 0; j < m; ++j) acc += tmp[p][j] * mt.at[j][q];
            g[static_cast<size_t>(p * a + q) * d.cout + co] = acc;
          }
        }
      }
      for (int xi = 0; xi < A2; ++xi) {
        for (int ci = 0; ci < d.cin; ++ci) {
          const float x = v[static_cast<size_t>(xi) * d.cin + ci];
          float* sr = s + (static_cast<size_t>(xi) * d.cin + ci) * d.cout;
          for (int co = 0; co < d.cout; ++co) sr[co] += x * g[static_cast<size_t>(xi) * d.cout + co];
        }
      }
    }
  }
  if (db) {
    for (int px = 0; px < d.oh * d.ow; ++px) {
      for (int co = 0; co < d.cout; ++co) db[co] += dout[static_cast<size_t>(px) * d.cout + co];
    }
  }
}

}  // namespace

// The twin of wino*_fwd_bf16: the fp32 twin's transforms, the transformed input rounded to
// bf16, the GEMM over channel pairs in one VDPBF16PS lane's order (bf16_scalar.hpp).
template <class F, class In, class Out>
void wino_fwd_bf16_ref_impl(Out* out, const In* in, const uint32_t* up, const float* bias,
                            const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu) {
  constexpr int a = F::a, A2 = a * a;
  static const Mat<F> mt;
  const int cp = (d.cin + 1) / 2, cop = (d.cout + 31) / 32 * 32;
  std::vector<float> mm(static_cast<size_t>(A2) * d.cout);
  std::vector<uint16_t> vb(static_cast<size_t>(A2) * 2 * cp, 0);
  ref_over_tiles<F>(in, mt, d, pad, ty0, ty1, [&](const std::vector<float>& v, int ty, int tx) {
    for (int xi = 0; xi < A2; ++xi) {
      for (int ci = 0; ci < d.cin; ++ci) {
        vb[static_cast<size_t>(xi) * 2 * cp + ci] = bf16s::bits(v[static_cast<size_t>(xi) * d.cin + ci]);
      }
    }
    for (int xi = 0; xi < A2; ++xi) {
      const uint16_t* vx = vb.data() + static_cast<size_t>(xi) * 2 * cp;
      for (int co = 0; co < d.cout; ++co) {
        float acc = 0.0f;
        for (int t = 0; t < cp; ++t) {
          const uint32_t pair = vx[2 * t] | static_cast<uint32_t>(vx[2 * t + 1]) << 16;
          acc = bf16s::dp_pair(acc, pair, up[(static_cast<size_t>(xi) * cp + t) * cop + co]);
        }
        mm[static_cast<size_t>(xi) * d.cout + co] = acc;
      }
    }
    ref_output_tile<F>(out, mm.data(), mt, d, ty, tx, bias, relu);
  });
}

template <class F>
void wino_fwd_bf16_ref(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                       const uint32_t* up, const float* bias, const Conv3x3Dims& d, int pad,
                       int ty0, int ty1, bool relu, float*) {
  if (in32) {
    if (out32) {
      wino_fwd_bf16_ref_impl<F>(out32, in32, up, bias, d, pad, ty0, ty1, relu);
    } else {
      wino_fwd_bf16_ref_impl<F>(out16, in32, up, bias, d, pad, ty0, ty1, relu);
    }
  } else if (out32) {
    wino_fwd_bf16_ref_impl<F>(out32, in16, up, bias, d, pad, ty0, ty1, relu);
  } else {
    wino_fwd_bf16_ref_impl<F>(out16, in16, up, bias, d, pad, ty0, ty1, relu);
  }
}

void fill_winograd_reference(Table& t) {
  t.wino2_fwd = wino_fwd_ref<wino::F2>;
  t.wino4_fwd = wino_fwd_ref<wino::F4>;
  t.wino2_wgrad = wino_wgrad_ref<wino::F2>;
  t.wino4_wgrad = wino_wgrad_ref<wino::F4>;
  t.wino2_fwd_bf16 = wino_fwd_bf16_ref<wino::F2>;
  t.wino4_fwd_bf16 = wino_fwd_bf16_ref<wino::F4>;
}

// ---- drivers ------------------------------------------------------------------------------------

namespace {

size_t image_size(int h, int w, int c) { return static_cast<size_t>(h) * w * c; }

// u (A2, cin, cout) = G w G^T per channel pair for w (3, 3, cin, cout), in fp64, rounded once.
template <class F>
void transform_weights(float* u, const float* w, int cin, int cout) {
  constexpr int a = F::a;
  const size_t nw = static_cast<size_t>(cin) * cout;
  std::vector<double> acc(nw);
  for (int p = 0; p < a; ++p) {
    for (int q = 0; q < a; ++q) {
      std::fill(acc.begin(), acc.end(), 0.0);
      for (int k = 0; k < 3; ++k) {
        for (int l = 0; l < 3; ++l) {
          const double c = F::G[p][k] * F::G[q][l];
          if (c == 0.0) continue;
          const float* wk = w + static_cast<size_t>(k * 3 + l) * nw;
          for (size_t j = 0; j < nw; ++j) acc[j] += c * wk[j];
        }
      }
      float* up = u + static_cast<size_t>(p * a + q) * nw;
      for (size_t j = 0; j < nw; ++j) up[j] = static_cast<float>(acc[j]);
    }
  }
}

int tile_size(ConvAlgo a) { return a == ConvAlgo::winograd2 ? 2 : 4; }

void transform_weights(float* u, const float* w, int cin, int cout, int m) {
  if (m == 2) {
    transform_weights<wino::F2>(u, w, cin, cout);
  } else {
    transform_weights<wino::F4>(u, w, cin, cout);
  }
}

// The forward kernel over (image, tile row) tasks: out (B, OH, OW, Cout) from in (B, IH, IW,
// Cin) padded by `pad` (dp describes one image as the kernel sees it).
// mask (input gradient only): din's rows of each tile row are multiplied by the layer below's
// ReLU mask right after the kernel wrote them.
// body(b, ty, scratch) over (image, tile row) tasks of the forward kernel's output (dp.oh, dp.ow);
// with a mask (input gradient only), din's rows of each tile row of `masked` (B, OH, OW, Cout)
// are multiplied by the layer below's ReLU mask right after the body wrote them.
template <int Slot, class Body>
void over_tile_rows(const Conv3x3Dims& dp, int batch, int m, size_t nscratch, float* masked,
                    const detail::ReluMask& mask, Body body) {
  const int nty = (dp.oh + m - 1) / m;
  const size_t osz = image_size(dp.oh, dp.ow, dp.cout), row = image_size(1, dp.ow, dp.cout);
  tbb::parallel_for(tbb::blocked_range<int>(0, batch * nty), [&](const tbb::blocked_range<int>& r) {
    float* sc = detail::thread_scratch<Slot, float>(nscratch);
    for (int t = r.begin(); t < r.end(); ++t) {
      const int b = t / nty, ty = t % nty;
      body(b, ty, sc);
      if (masked && mask.on()) {
        const int y0 = ty * m, y1 = std::min(dp.oh, y0 + m);
        mask.apply(masked, b * osz + y0 * row, static_cast<size_t>(y1 - y0) * row);
      }
    }
  });
}

// The forward kernel over (image, tile row) tasks: out (B, OH, OW, Cout) from in (B, IH, IW,
// Cin) padded by `pad` (dp describes one image as the kernel sees it).
void run_forward(float* out, const float* in, const float* u, const float* bias,
                 const Conv3x3Dims& dp, int pad, int batch, bool relu, const Table& k, int m,
                 const detail::ReluMask& mask = {}) {
  auto fwd = m == 2 ? k.wino2_fwd : k.wino4_fwd;
  const int a = m + 2, ntx = (dp.ow + m - 1) / m;
  const size_t isz = image_size(dp.ih, dp.iw, dp.cin), osz = image_size(dp.oh, dp.ow, dp.cout);
  const size_t nscratch = static_cast<size_t>(a) * a * ntx * (dp.cin + dp.cout);
  over_tile_rows<12>(dp, batch, m, nscratch, out, mask, [&](int b, int ty, float* sc) {
    fwd(out + b * osz, in + b * isz, u, bias, dp, pad, ty, ty + 1, relu, sc);
  });
}

}  // namespace

void detail::winograd_forward(float* out, const float* in, const float* w, const float* bias,
                              const Conv3x3Dims& d, int batch, bool relu, const Table& k,
                              ConvAlgo a) {
  const int m = tile_size(a);
  float* u = thread_scratch<10, float>(static_cast<size_t>(m + 2) * (m + 2) * d.cin * d.cout);
  transform_weights(u, w, d.cin, d.cout, m);
  run_forward(out, in, u, bias, d, 0, batch, relu, k, m);
}

void detail::winograd_backward_input(float* din, const float* dout, const float* w,
                                     const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                     const Table& k, ConvAlgo a, const ReluMask& mask) {
  const int m = tile_size(a);
  // wt (3, 3, Cout, Cin): the flipped, transposed kernel, as for the direct driver.
  float* wt = ws.wt();
  detail::flip_transpose_3x3(wt, w, d);
  float* u = thread_scratch<11, float>(static_cast<size_t>(m + 2) * (m + 2) * d.cin * d.cout);
  transform_weights(u, wt, d.cout, d.cin, m);
  const Conv3x3Dims dp{d.oh, d.ow, d.cout, d.cin, 1, d.ih, d.iw};
  run_forward(din, dout, u, nullptr, dp, 2, batch, false, k, m, mask);
}

namespace {

// up (A2, CP, COP) pairs of the bf16-rounded transformed weights (isa_table.hpp's layout).
std::vector<uint32_t> pack_transformed_bf16(const float* w, int cin, int cout, int m) {
  const int a = m + 2, A2 = a * a, cp = (cin + 1) / 2, cop = (cout + 31) / 32 * 32;
  const size_t nw = static_cast<size_t>(cin) * cout;
  float* u = detail::thread_scratch<14, float>(A2 * nw);
  transform_weights(u, w, cin, cout, m);
  std::vector<uint32_t> up(static_cast<size_t>(A2) * cp * cop, 0u);
  for (int xi = 0; xi < A2; ++xi) {
    for (int ci = 0; ci < cin; ++ci) {
      const float* ur = u + xi * nw + static_cast<size_t>(ci) * cout;
      uint32_t* pr = up.data() + (static_cast<size_t>(xi) * cp + ci / 2) * cop;
      const int shift = ci % 2 ? 16 : 0;
      for (int co = 0; co < cout; ++co) pr[co] |= static_cast<uint32_t>(bf16s::bits(ur[co])) << shift;
    }
  }
  return up;
}

// The bf16 forward kernel over (image, tile row) tasks, as run_forward; one of out32 / out16 and
// one of in32 / in16 non-null (isa_table.hpp).
void run_forward_bf16(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                      const uint32_t* up, const float* bias, const Conv3x3Dims& dp, int pad,
                      int batch, bool relu, const Table& k, int m,
                      const detail::ReluMask& mask = {}) {
  auto fwd = m == 2 ? k.wino2_fwd_bf16 : k.wino4_fwd_bf16;
  if (!fwd) {
    throw Error(std::string("Winograd in bf16 needs the bf16 Winograd kernels, which the '") +
                k.name + "' kernel table does not have");
  }
  const int a = m + 2, ntx = (dp.ow + m - 1) / m;
  const size_t isz = image_size(dp.ih, dp.iw, dp.cin), osz = image_size(dp.oh, dp.ow, dp.cout);
  const size_t nscratch = static_cast<size_t>(a) * a * std::min(ntx, kWinoGroup) *
                          ((dp.cin + 1) / 2 + detail::round32(dp.cout));
  auto at = [](auto* p, size_t off) { return p ? p + off : nullptr; };
  over_tile_rows<15>(dp, batch, m, nscratch, out32, mask, [&](int b, int ty, float* sc) {
    fwd(at(out32, b * osz), at(out16, b * osz), at(in32, b * isz), at(in16, b * isz), up, bias, dp,
        pad, ty, ty + 1, relu, sc);
  });
}

}  // namespace

void detail::winograd_forward_bf16(float* out32, uint16_t* out16, const float* in32,
                                   const uint16_t* in16, const float* w, const float* bias,
                                   const Conv3x3Dims& d, int batch, bool relu, const Table& k,
                                   ConvAlgo a) {
  const int m = tile_size(a);
  const std::vector<uint32_t> up = pack_transformed_bf16(w, d.cin, d.cout, m);
  run_forward_bf16(out32, out16, in32, in16, up.data(), bias, d, 0, batch, relu, k, m);
}

void detail::winograd_backward_input_bf16(float* din, const float* dout, const float* w,
                                          const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                          const Table& k, ConvAlgo a, const ReluMask& mask) {
  const int m = tile_size(a);
  float* wt = ws.wt();
  detail::flip_transpose_3x3(wt, w, d);
  const std::vector<uint32_t> up = pack_transformed_bf16(wt, d.cout, d.cin, m);
  const Conv3x3Dims dp{d.oh, d.ow, d.cout, d.cin, 1, d.ih, d.iw};
  run_forward_bf16(din, nullptr, dout, nullptr, up.data(), nullptr, dp, 2, batch, false, k, m, mask);
}

void detail::winograd_backward_weight(float* dw, float* db, const float* in, const float* dout,
                                      const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                      const Table& k, ConvAlgo a) {
  if (batch > ws.max_batch()) throw Error("conv3x3_backward_weight: batch exceeds workspace");
  const int m = tile_size(a), al = m + 2, A2 = al * al;
  auto wgrad = m == 2 ? k.wino2_wgrad : k.wino4_wgrad;
  const int chunks = (batch + kWinoWgradChunk - 1) / kWinoWgradChunk;
  const size_t nw = static_cast<size_t>(d.cin) * d.cout, ns = A2 * nw, stride = ns + d.cout;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  const int ntx = (d.ow + m - 1) / m;
  const size_t nscratch = static_cast<size_t>(A2) * kWinoWgradBand * ntx * (d.cin + d.cout);
  float* partials = ws.partials();
  tbb::parallel_for(0, chunks, [&](int c) {
    float* p = partials + c * stride;
    std::memset(p, 0, sizeof(float) * stride);
    float* sc = thread_scratch<13, float>(nscratch);
    const int b1 = std::min(batch, (c + 1) * kWinoWgradChunk);
    for (int b = c * kWinoWgradChunk; b < b1; ++b) {
      wgrad(p, p + ns, in + b * isz, dout + b * osz, d, sc);
    }
  });
  // Sum the chunks in chunk order, then dw += G^T S G per channel pair (fp64).
  const double (*G)[3] = m == 2 ? wino::F2::G : wino::F4::G;
  constexpr size_t kBlock = 256;
  const size_t nblocks = (nw + kBlock - 1) / kBlock;
  tbb::parallel_for(size_t{0}, nblocks, [&](size_t blk) {
    const size_t j0 = blk * kBlock, j1 = std::min(nw, j0 + kBlock);
    std::vector<double> sx(A2);
    for (size_t j = j0; j < j1; ++j) {
      for (int xi = 0; xi < A2; ++xi) {
        float acc = partials[xi * nw + j];
        for (int c = 1; c < chunks; ++c) acc += partials[c * stride + xi * nw + j];
        sx[xi] = acc;
      }
      for (int ky = 0; ky < 3; ++ky) {
        for (int kx = 0; kx < 3; ++kx) {
          double acc = 0.0;
          for (int p = 0; p < al; ++p) {
            if (G[p][ky] == 0.0) continue;
            double row = 0.0;
            for (int q = 0; q < al; ++q) row += G[q][kx] * sx[p * al + q];
            acc += G[p][ky] * row;
          }
          dw[(ky * 3 + kx) * nw + j] += static_cast<float>(acc);
        }
      }
    }
  });
  if (db) {
    for (int co = 0; co < d.cout; ++co) {
      float acc = partials[ns + co];
      for (int c = 1; c < chunks; ++c) acc += partials[c * stride + ns + co];
      db[co] += acc;
    }
  }
}

}  // namespace hands::kernels
