// Threaded drivers of the ResNet kernels (resnet_kernels.hpp): padding, pixel offsets, the task
// partition (a function of the shapes only) and the fixed-order reductions.
#include "learn/kernels/resnet_kernels.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/error.hpp"
#include "learn/kernels/driver_util.hpp"

namespace hands::kernels {
namespace {

constexpr int64_t kPixelBlock = 384;  // output pixels per forward task
constexpr int kChanBlock = 64;        // channels per task (forward, input gradient, wgrad)
// Weight-gradient partials: enough (chunk x channel-block) tasks to balance the threads
// (kWgradTasks), as few partials as that allows (each is a whole weight tensor to zero and sum:
// 9.4 MB for stage 4), at least kWgradPixels output pixels each.
constexpr int64_t kWgradPixels = 1024;
constexpr int kWgradTasks = 16;
constexpr int64_t kBnRows = 1024;       // rows per BatchNorm partial

struct ResTables {
  ResTable ref{}, avx2{}, avx512{}, avx512bf16{};
  ResTables() {
    fill_res_reference(ref);
    fill_res_avx2(avx2);
    fill_res_avx512(avx512);
    // Compiled with the bf16 flags: filled only where the CPU runs them (dispatch.cpp's rule).
    if (isa_supported(Isa::avx512bf16)) fill_res_avx512bf16(avx512bf16);
  }
};

size_t sz(int64_t x) { return static_cast<size_t>(x); }

void check(const ConvDims& d, int batch, const char* what) {
  if (batch < 1) throw Error(std::string(what) + ": batch must be >= 1");
  const ConvDims e = make_conv_dims(d.ih, d.iw, d.cin, d.cout, d.k, d.stride, d.pad);
  if (e.oh != d.oh || e.ow != d.ow || e.ihp != d.ihp || e.iwp != d.iwp) {
    throw Error(std::string(what) + ": inconsistent ConvDims (build them with make_conv_dims)");
  }
}

// ws.offs[q] for every output pixel of the batch.
void fill_offsets(ResConvWorkspace& ws, const ConvDims& d, int batch) {
  const int64_t q_n = int64_t{batch} * d.oh * d.ow;
  if (ws.offs.size() < sz(q_n)) ws.offs.resize(sz(q_n));
  const int64_t img = int64_t{d.ihp} * d.iwp * d.cin;
  int64_t q = 0;
  for (int b = 0; b < batch; ++b) {
    for (int oy = 0; oy < d.oh; ++oy) {
      for (int ox = 0; ox < d.ow; ++ox) {
        ws.offs[sz(q++)] = b * img + (int64_t{oy} * d.stride * d.iwp + int64_t{ox} * d.stride) * d.cin;
      }
    }
  }
}

// ws.pad (B, IHP, IWP, Cin) = in zero-padded, as float(x) / div (IEEE division: the same floats
// as the caller's x / 255).
template <class S>
void pad_input(ResConvWorkspace& ws, const S* in, const ConvDims& d, int batch, float div) {
  const size_t img = sz(int64_t{d.ihp} * d.iwp * d.cin);
  if (ws.pad.size() < img * sz(batch)) ws.pad.resize(img * sz(batch));
  float* pad = ws.pad.data();
  tbb::parallel_for(0, batch, [&](int b) {
    float* dst = pad + sz(b) * img;
    std::memset(dst, 0, img * sizeof(float));
    const size_t row = sz(int64_t{d.iw} * d.cin);
    for (int y = 0; y < d.ih; ++y) {
      const S* s = in + (sz(b) * sz(d.ih) + sz(y)) * row;
      float* t = dst + (sz(y + d.pad) * sz(d.iwp) + sz(d.pad)) * sz(d.cin);
      for (size_t i = 0; i < row; ++i) t[i] = static_cast<float>(s[i]) / div;
    }
  });
}

void forward_padded(float* out, const float* w, const ConvDims& d, int batch,
                    ResConvWorkspace& ws, const ResTable& t) {
  fill_offsets(ws, d, batch);
  const int64_t q_n = int64_t{batch} * d.oh * d.ow;
  const int64_t nq = (q_n + kPixelBlock - 1) / kPixelBlock;
  const int nc = (d.cout + kChanBlock - 1) / kChanBlock;
  const float* pad = ws.pad.data();
  const int64_t* offs = ws.offs.data();
  tbb::parallel_for(int64_t{0}, nq * nc, [&](int64_t task) {
    const int64_t qb = task / nc;
    const int cb = static_cast<int>(task % nc);
    const int64_t q0 = qb * kPixelBlock, q1 = std::min(q_n, q0 + kPixelBlock);
    const int c0 = cb * kChanBlock, c1 = std::min(d.cout, c0 + kChanBlock);
    t.conv_fwd(out, pad, offs, w, d, q0, q1, c0, c1);
  });
}

void wgrad_padded(float* dw, const float* dout, const ConvDims& d, int batch,
                  ResConvWorkspace& ws, const ResTable& t) {
  fill_offsets(ws, d, batch);
  const int chunk = conv_wgrad_chunk(d, batch);
  const int nchunks = (batch + chunk - 1) / chunk;
  const size_t wsize = sz(int64_t{d.k} * d.k * d.cin * d.cout);
  if (ws.partials.size() < wsize * sz(nchunks)) ws.partials.resize(wsize * sz(nchunks));
  float* parts = ws.partials.data();
  const int nc = (d.cout + kChanBlock - 1) / kChanBlock;
  const int64_t px = int64_t{d.oh} * d.ow;
  const float* pad = ws.pad.data();
  const int64_t* offs = ws.offs.data();
  tbb::parallel_for(0, nchunks, [&](int c) {
    std::memset(parts + sz(c) * wsize, 0, wsize * sizeof(float));
  });
  tbb::parallel_for(0, nchunks * nc, [&](int task) {
    const int c = task / nc, cb = task % nc;
    const int64_t q0 = int64_t{c} * chunk * px;
    const int64_t q1 = std::min<int64_t>(batch, int64_t{c + 1} * chunk) * px;
    const int c0 = cb * kChanBlock, c1 = std::min(d.cout, c0 + kChanBlock);
    t.conv_wgrad(parts + sz(c) * wsize, pad, offs, dout, d, q0, q1, c0, c1);
  });
  // dw += partials in chunk order, split over elements.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, wsize, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i < r.end(); ++i) {
      float s = parts[i];
      for (int c = 1; c < nchunks; ++c) s += parts[sz(c) * wsize + i];
      dw[i] += s;
    }
  });
}

// ---- bf16 --------------------------------------------------------------------------------

bool has_bf16(const ResTable& t) {
  return t.to_bf16 && t.pack_pairs && t.conv_fwd_bf16 && t.conv_bwd_input_bf16 && t.conv_wgrad_bf16;
}

void require(const ResTable& t, const char* what) {
  if (!has_bf16(t)) {
    throw Error(std::string(what) + ": Precision::bf16 needs bf16 kernels, which the '" +
                isa_name(t.isa) + "' ResNet table does not have (AVX512_BF16: the avx512bf16 table)");
  }
}

// One input row (n = IW Cin values) as floats: the row itself, or u8 / div in `tmp`.
const float* row_floats(const float* s, size_t n, float div, float* tmp) {
  (void)n;
  (void)div;
  (void)tmp;
  return s;
}
const float* row_floats(const uint8_t* s, size_t n, float div, float* tmp) {
  for (size_t i = 0; i < n; ++i) tmp[i] = static_cast<float>(s[i]) / div;
  return tmp;
}

// Zeroes the padding of one padded image (IHP, IWP, Cin) of T: the top and bottom pad rows and
// the left and right pad columns of the rows between (the interior is written by the caller).
template <class T>
void zero_border(T* img, const ConvDims& d) {
  const size_t rowp = sz(d.iwp) * sz(d.cin), side = sz(d.pad) * sz(d.cin);
  std::memset(img, 0, sz(d.pad) * rowp * sizeof(T));
  std::memset(img + sz(d.pad + d.ih) * rowp, 0, sz(d.ihp - d.pad - d.ih) * rowp * sizeof(T));
  for (int y = d.pad; y < d.pad + d.ih; ++y) {
    T* r = img + sz(y) * rowp;
    std::memset(r, 0, side * sizeof(T));
    std::memset(r + side + sz(d.iw) * sz(d.cin), 0, (rowp - side - sz(d.iw) * sz(d.cin)) * sizeof(T));
  }
}

// ws.pad16 (B, IHP, IWP, Cin) bf16 = bf16(in / div) zero-padded, + kResBf16Slack zeros.
template <class S>
void pad_input_bf16(ResConvWorkspace& ws, const S* in, const ConvDims& d, int batch, float div,
                    const ResTable& t) {
  const size_t img = sz(int64_t{d.ihp} * d.iwp * d.cin);
  const size_t total = img * sz(batch) + kResBf16Slack;
  if (ws.pad16.size() < total) ws.pad16.resize(total);
  uint16_t* pad = ws.pad16.data();
  std::fill(pad + img * sz(batch), pad + total, uint16_t{0});
  const size_t row = sz(int64_t{d.iw} * d.cin);
  tbb::parallel_for(0, batch, [&](int b) {
    uint16_t* dst = pad + sz(b) * img;
    float* tmp = detail::thread_scratch<4, float>(row);
    zero_border(dst, d);
    for (int y = 0; y < d.ih; ++y) {
      const S* s = in + (sz(b) * sz(d.ih) + sz(y)) * row;
      t.to_bf16(dst + (sz(y + d.pad) * sz(d.iwp) + sz(d.pad)) * sz(d.cin), row_floats(s, row, div, tmp), row);
    }
  });
}

// ws.pad32 (ceil(B / 2), IHP, IWP, Cin) pairs = (image 2i, image 2i + 1) of bf16(in / div)
// zero-padded (a missing last image is zeros).
template <class S>
void pad_input_pairs(ResConvWorkspace& ws, const S* in, const ConvDims& d, int batch, float div,
                     const ResTable& t) {
  const int b2 = (batch + 1) / 2;
  const size_t img = sz(int64_t{d.ihp} * d.iwp * d.cin);
  if (ws.pad32.size() < img * sz(b2)) ws.pad32.resize(img * sz(b2));
  uint32_t* pad = ws.pad32.data();
  const size_t row = sz(int64_t{d.iw} * d.cin);
  tbb::parallel_for(0, b2, [&](int i) {
    uint32_t* dst = pad + sz(i) * img;
    float* tmp = detail::thread_scratch<4, float>(2 * row);
    zero_border(dst, d);
    const bool two = 2 * i + 1 < batch;
    for (int y = 0; y < d.ih; ++y) {
      const S* lo = in + (sz(2 * i) * sz(d.ih) + sz(y)) * row;
      const float* lf = row_floats(lo, row, div, tmp);
      const float* hf = two ? row_floats(lo + sz(d.ih) * row, row, div, tmp + row) : nullptr;
      t.pack_pairs(dst + (sz(y + d.pad) * sz(d.iwp) + sz(d.pad)) * sz(d.cin), lf, hf, row);
    }
  });
}

void forward_padded_bf16(float* out, const float* w, const ConvDims& d, int batch,
                         ResConvWorkspace& ws, const ResTable& t) {
  // wp (K, KP, Cout): rows 2t, 2t + 1 of each (K Cin, Cout) slab, zero beyond.
  const int run = d.k * d.cin, kp = (run + 1) / 2;
  const size_t cout = sz(d.cout);
  if (ws.wp.size() < sz(d.k) * sz(kp) * cout) ws.wp.resize(sz(d.k) * sz(kp) * cout);
  uint32_t* wp = ws.wp.data();
  tbb::parallel_for(0, d.k * kp, [&](int r) {
    const int ky = r / kp, tp = r % kp;
    const float* lo = w + (sz(ky) * sz(run) + sz(2 * tp)) * cout;
    t.pack_pairs(wp + sz(r) * cout, lo, 2 * tp + 1 < run ? lo + cout : nullptr, cout);
  });
  fill_offsets(ws, d, batch);
  const int64_t q_n = int64_t{batch} * d.oh * d.ow;
  const int64_t nq = (q_n + kPixelBlock - 1) / kPixelBlock;
  const int nc = (d.cout + kChanBlock - 1) / kChanBlock;
  const uint16_t* pad = ws.pad16.data();
  const int64_t* offs = ws.offs.data();
  tbb::parallel_for(int64_t{0}, nq * nc, [&](int64_t task) {
    const int64_t qb = task / nc;
    const int cb = static_cast<int>(task % nc);
    const int64_t q0 = qb * kPixelBlock, q1 = std::min(q_n, q0 + kPixelBlock);
    const int c0 = cb * kChanBlock, c1 = std::min(d.cout, c0 + kChanBlock);
    t.conv_fwd_bf16(out, pad, offs, wp, d, q0, q1, c0, c1);
  });
}

void wgrad_padded_bf16(float* dw, const float* dout, const ConvDims& d, int batch,
                       ResConvWorkspace& ws, const ResTable& t) {
  const int b2 = (batch + 1) / 2;
  const int64_t px = int64_t{d.oh} * d.ow;
  const size_t blk = sz(px) * sz(d.cout);
  // g32 (ceil(B / 2) OH OW, Cout) pairs of dout's images.
  if (ws.g32.size() < blk * sz(b2)) ws.g32.resize(blk * sz(b2));
  uint32_t* g32 = ws.g32.data();
  tbb::parallel_for(0, b2, [&](int i) {
    const float* lo = dout + sz(2 * i) * blk;
    t.pack_pairs(g32 + sz(i) * blk, lo, 2 * i + 1 < batch ? lo + blk : nullptr, blk);
  });
  fill_offsets(ws, d, b2);  // the window offsets of the pair images (uint32 units)
  const int chunk2 = conv_wgrad_chunk(d, batch, Precision::bf16) / 2;
  const int nchunks = (b2 + chunk2 - 1) / chunk2;
  const size_t wsize = sz(int64_t{d.k} * d.k * d.cin * d.cout);
  if (ws.partials.size() < wsize * sz(nchunks)) ws.partials.resize(wsize * sz(nchunks));
  float* parts = ws.partials.data();
  const int nc = (d.cout + kChanBlock - 1) / kChanBlock;
  const uint32_t* pad = ws.pad32.data();
  const int64_t* offs = ws.offs.data();
  tbb::parallel_for(0, nchunks, [&](int c) {
    std::memset(parts + sz(c) * wsize, 0, wsize * sizeof(float));
  });
  tbb::parallel_for(0, nchunks * nc, [&](int task) {
    const int c = task / nc, cb = task % nc;
    const int64_t q0 = int64_t{c} * chunk2 * px;
    const int64_t q1 = std::min<int64_t>(b2, int64_t{c + 1} * chunk2) * px;
    const int c0 = cb * kChanBlock, c1 = std::min(d.cout, c0 + kChanBlock);
    t.conv_wgrad_bf16(parts + sz(c) * wsize, pad, offs, g32, d, q0, q1, c0, c1);
  });
  tbb::parallel_for(tbb::blocked_range<size_t>(0, wsize, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i < r.end(); ++i) {
      float s = parts[i];
      for (int c = 1; c < nchunks; ++c) s += parts[sz(c) * wsize + i];
      dw[i] += s;
    }
  });
}

const ResTable& pick(const Table& k, Precision p, const char* what) {
  if (p == Precision::bf16) detail::require_bf16(k, what);
  return res_table(k);
}

}  // namespace

ConvDims make_conv_dims(int ih, int iw, int cin, int cout, int k, int stride, int pad) {
  if (k < 1 || stride < 1 || pad < 0) throw Error("conv: kernel and stride must be >= 1, pad >= 0");
  if (pad >= k) throw Error("conv: pad must be smaller than the kernel");
  if (cin < 1 || cout < 1) throw Error("conv: channel counts must be >= 1");
  if (ih + 2 * pad < k || iw + 2 * pad < k) throw Error("conv: padded input smaller than the kernel");
  ConvDims d{ih, iw, cin, cout, k, stride, pad, 0, 0, ih + 2 * pad, iw + 2 * pad};
  d.oh = (d.ihp - k) / stride + 1;
  d.ow = (d.iwp - k) / stride + 1;
  return d;
}

const ResTable& res_table(const Table& k) {
  static const ResTables t;
  switch (k.isa) {
    case Isa::reference:
      return t.ref;
    case Isa::avx2:
      return t.avx2;
    case Isa::avx512:
      return t.avx512;
    default:
      return t.avx512bf16;  // avx512bf16, amx (only reached on a CPU with AVX512_BF16)
  }
}

int conv_wgrad_chunk(const ConvDims& d, int batch, Precision p) {
  const int64_t px = int64_t{d.oh} * d.ow;
  const int nc = (d.cout + kChanBlock - 1) / kChanBlock;
  const int64_t chunks = (kWgradTasks + nc - 1) / nc;
  const int64_t by_pixels = (kWgradPixels + px - 1) / px;
  const int64_t by_count = (batch + chunks - 1) / chunks;
  const int c = static_cast<int>(std::max<int64_t>({1, by_pixels, by_count}));
  return p == Precision::bf16 ? (c + 1) / 2 * 2 : c;
}

void conv_forward(float* out, const float* in, const float* w, const ConvDims& d, int batch,
                  ResConvWorkspace& ws, const Table& k, Precision p) {
  conv_forward(out, in, w, d, batch, ws, pick(k, p, "conv_forward"), p);
}

void conv_forward_u8(float* out, const uint8_t* in, const float* w, const ConvDims& d, int batch,
                     ResConvWorkspace& ws, const Table& k, Precision p) {
  conv_forward_u8(out, in, w, d, batch, ws, pick(k, p, "conv_forward_u8"), p);
}

void conv_backward_weight(float* dw, const float* in, const float* dout, const ConvDims& d,
                          int batch, ResConvWorkspace& ws, const Table& k, Precision p) {
  conv_backward_weight(dw, in, dout, d, batch, ws, pick(k, p, "conv_backward_weight"), p);
}

void conv_backward_weight_u8(float* dw, const uint8_t* in, const float* dout, const ConvDims& d,
                             int batch, ResConvWorkspace& ws, const Table& k, Precision p) {
  conv_backward_weight_u8(dw, in, dout, d, batch, ws, pick(k, p, "conv_backward_weight_u8"), p);
}

void conv_backward_input(float* din, const float* dout, const float* w, const ConvDims& d,
                         int batch, ResConvWorkspace& ws, const Table& k, Precision p) {
  conv_backward_input(din, dout, w, d, batch, ws, pick(k, p, "conv_backward_input"), p);
}

namespace {

// The forward and weight gradient of float or uint8 (read as x / 255) input: pad (to bf16, or to
// bf16 image pairs for the weight gradient), then the padded driver of the precision.
template <class S>
void forward_any(float* out, const S* in, const float* w, const ConvDims& d, int batch, ResConvWorkspace& ws,
                 const ResTable& t, Precision p, float div, const char* what) {
  check(d, batch, what);
  if (p == Precision::bf16) {
    require(t, what);
    pad_input_bf16(ws, in, d, batch, div, t);
    forward_padded_bf16(out, w, d, batch, ws, t);
    return;
  }
  pad_input(ws, in, d, batch, div);
  forward_padded(out, w, d, batch, ws, t);
}

template <class S>
void wgrad_any(float* dw, const S* in, const float* dout, const ConvDims& d, int batch, ResConvWorkspace& ws,
               const ResTable& t, Precision p, float div, const char* what) {
  check(d, batch, what);
  if (p == Precision::bf16) {
    require(t, what);
    pad_input_pairs(ws, in, d, batch, div, t);
    wgrad_padded_bf16(dw, dout, d, batch, ws, t);
    return;
  }
  pad_input(ws, in, d, batch, div);
  wgrad_padded(dw, dout, d, batch, ws, t);
}

}  // namespace

void conv_forward(float* out, const float* in, const float* w, const ConvDims& d, int batch,
                  ResConvWorkspace& ws, const ResTable& t, Precision p) {
  forward_any(out, in, w, d, batch, ws, t, p, 1.0f, "conv_forward");
}

void conv_forward_u8(float* out, const uint8_t* in, const float* w, const ConvDims& d, int batch,
                     ResConvWorkspace& ws, const ResTable& t, Precision p) {
  forward_any(out, in, w, d, batch, ws, t, p, 255.0f, "conv_forward_u8");
}

void conv_backward_weight(float* dw, const float* in, const float* dout, const ConvDims& d,
                          int batch, ResConvWorkspace& ws, const ResTable& t, Precision p) {
  wgrad_any(dw, in, dout, d, batch, ws, t, p, 1.0f, "conv_backward_weight");
}

void conv_backward_weight_u8(float* dw, const uint8_t* in, const float* dout, const ConvDims& d,
                             int batch, ResConvWorkspace& ws, const ResTable& t, Precision p) {
  wgrad_any(dw, in, dout, d, batch, ws, t, p, 255.0f, "conv_backward_weight_u8");
}

void conv_backward_input(float* din, const float* dout, const float* w, const ConvDims& d,
                         int batch, ResConvWorkspace& ws, const ResTable& t, Precision p) {
  check(d, batch, "conv_backward_input");
  const bool bf16 = p == Precision::bf16;
  if (bf16) require(t, "conv_backward_input");
  fill_offsets(ws, d, batch);
  // fp32: wt (K, K, Cout, Cin), per tap w transposed. bf16: wtp (K K, COP, Cin) pairs
  // (w[tap][ci][2t], w[tap][ci][2t + 1]), which are adjacent in w: round each tap's (Cin, Cout)
  // to bf16 rows of 2 COP (zero beyond Cout), then transpose those rows' uint32 pairs.
  const size_t taps = sz(int64_t{d.k} * d.k), nw = sz(int64_t{d.cin} * d.cout);
  const int cop = (d.cout + 1) / 2;
  const int64_t q_n = int64_t{batch} * d.oh * d.ow;
  if (!bf16) {
    if (ws.wt.size() < taps * nw) ws.wt.resize(taps * nw);
    tbb::parallel_for(size_t{0}, taps, [&](size_t tp) {
      for (int ci = 0; ci < d.cin; ++ci) {
        for (int co = 0; co < d.cout; ++co) {
          ws.wt[tp * nw + sz(co) * sz(d.cin) + sz(ci)] = w[tp * nw + sz(ci) * sz(d.cout) + sz(co)];
        }
      }
    });
  } else {
    const size_t np = taps * sz(cop) * sz(d.cin);
    if (ws.wp.size() < np) ws.wp.resize(np);
    tbb::parallel_for(size_t{0}, taps, [&](size_t tp) {
      uint16_t* rows = detail::thread_scratch<5, uint16_t>(sz(d.cin) * 2 * sz(cop));
      for (int ci = 0; ci < d.cin; ++ci) {
        uint16_t* r = rows + sz(ci) * 2 * sz(cop);
        t.to_bf16(r, w + tp * nw + sz(ci) * sz(d.cout), sz(d.cout));
        if (d.cout % 2) r[d.cout] = 0;
      }
      uint32_t* dst = ws.wp.data() + tp * sz(cop) * sz(d.cin);
      for (int ci = 0; ci < d.cin; ++ci) {
        const uint16_t* r = rows + sz(ci) * 2 * sz(cop);
        for (int tq = 0; tq < cop; ++tq) {
          dst[sz(tq) * sz(d.cin) + sz(ci)] = r[2 * tq] | static_cast<uint32_t>(r[2 * tq + 1]) << 16;
        }
      }
    });
    // g16 (q, 2 COP) = bf16(dout), zero beyond Cout.
    const size_t ldo = 2 * sz(cop);
    if (ws.g16.size() < sz(q_n) * ldo) ws.g16.resize(sz(q_n) * ldo);
    uint16_t* g16 = ws.g16.data();
    const int64_t px = int64_t{d.oh} * d.ow;
    tbb::parallel_for(0, batch, [&](int b) {
      if (ldo == sz(d.cout)) {
        t.to_bf16(g16 + sz(b) * sz(px) * ldo, dout + sz(b) * sz(px) * sz(d.cout), sz(px) * ldo);
        return;
      }
      for (int64_t q = b * px; q < (b + 1) * px; ++q) {
        t.to_bf16(g16 + sz(q) * ldo, dout + sz(q) * sz(d.cout), sz(d.cout));
        g16[sz(q) * ldo + ldo - 1] = 0;
      }
    });
  }
  const size_t img = sz(int64_t{d.ihp} * d.iwp * d.cin);
  if (ws.pad.size() < img * sz(batch)) ws.pad.resize(img * sz(batch));
  float* pad = ws.pad.data();
  tbb::parallel_for(0, batch, [&](int b) { std::memset(pad + sz(b) * img, 0, img * sizeof(float)); });
  // Tasks own whole images (the scatter of neighbouring pixels overlaps) x a channel block.
  const int64_t px = int64_t{d.oh} * d.ow;
  const int chunk = static_cast<int>(std::max<int64_t>(1, kPixelBlock / px));
  const int nchunks = (batch + chunk - 1) / chunk;
  const int nc = (d.cin + kChanBlock - 1) / kChanBlock;
  const float* wt = ws.wt.data();
  const int64_t* offs = ws.offs.data();
  tbb::parallel_for(0, nchunks * nc, [&](int task) {
    const int c = task / nc, cb = task % nc;
    const int64_t q0 = int64_t{c} * chunk * px;
    const int64_t q1 = std::min<int64_t>(batch, int64_t{c + 1} * chunk) * px;
    const int c0 = cb * kChanBlock, c1 = std::min(d.cin, c0 + kChanBlock);
    if (bf16) {
      t.conv_bwd_input_bf16(pad, ws.g16.data(), offs, ws.wp.data(), d, q0, q1, c0, c1);
    } else {
      t.conv_bwd_input(pad, dout, offs, wt, d, q0, q1, c0, c1);
    }
  });
  // din = the interior of the padded gradient.
  tbb::parallel_for(0, batch, [&](int b) {
    const size_t row = sz(int64_t{d.iw} * d.cin);
    for (int y = 0; y < d.ih; ++y) {
      const float* s = pad + sz(b) * img + (sz(y + d.pad) * sz(d.iwp) + sz(d.pad)) * sz(d.cin);
      std::memcpy(din + (sz(b) * sz(d.ih) + sz(y)) * row, s, row * sizeof(float));
    }
  });
}

// ---- BatchNorm ----------------------------------------------------------------------------

namespace {

// Per-chunk double partials of `cols` values each, summed in chunk order into out (cols).
template <class F>
void chunked_sums(double* out, int cols, int64_t rows, F&& fill) {
  const int64_t nch = std::max<int64_t>(1, (rows + kBnRows - 1) / kBnRows);
  double* parts = detail::thread_scratch<1, double>(sz(nch) * sz(cols));
  tbb::parallel_for(int64_t{0}, nch, [&](int64_t ch) {
    double* p = parts + sz(ch) * sz(cols);
    std::fill(p, p + cols, 0.0);
    fill(p, ch * kBnRows, std::min(rows, (ch + 1) * kBnRows));
  });
  std::fill(out, out + cols, 0.0);
  for (int64_t ch = 0; ch < nch; ++ch) {
    for (int i = 0; i < cols; ++i) out[i] += parts[sz(ch) * sz(cols) + sz(i)];
  }
}

void apply_rows(const ResTable& t, float* y, const float* x, const float* scale, const float* shift,
                const float* res, bool relu, int64_t rows, int c) {
  tbb::parallel_for(tbb::blocked_range<int64_t>(0, rows, kBnRows), [&](const tbb::blocked_range<int64_t>& r) {
    t.bn_apply(y, x, scale, shift, res, relu, r.begin(), r.end(), c);
  });
}

void check_bn(int64_t rows, int c, const char* what) {
  if (rows < 1 || c < 1) throw Error(std::string(what) + ": rows and channels must be >= 1");
}

}  // namespace

void batchnorm_forward_train(float* y, float* mean, float* rstd, float* running_mean,
                             float* running_var, const float* x, const float* gamma,
                             const float* beta, const float* res, bool relu, int64_t rows, int c,
                             float momentum, float eps, const Table& k) {
  check_bn(rows, c, "batchnorm_forward_train");
  const ResTable& t = res_table(k);
  std::vector<double>& s = *detail::thread_scratch<2, std::vector<double>>(1);
  s.assign(sz(3) * sz(c), 0.0);
  double* sum = s.data();
  double* ssd = sum + c;
  chunked_sums(sum, c, rows, [&](double* p, int64_t r0, int64_t r1) {
    t.bn_sums(p, nullptr, x, nullptr, r0, r1, c);
  });
  const double n = static_cast<double>(rows);
  for (int i = 0; i < c; ++i) mean[i] = static_cast<float>(sum[i] / n);
  chunked_sums(ssd, c, rows, [&](double* p, int64_t r0, int64_t r1) {
    t.bn_sums(nullptr, p, x, mean, r0, r1, c);
  });
  std::vector<float>& sc = *detail::thread_scratch<3, std::vector<float>>(1);
  sc.resize(sz(2) * sz(c));
  for (int i = 0; i < c; ++i) {
    const double var = ssd[i] / n;
    rstd[i] = static_cast<float>(1.0 / std::sqrt(var + eps));
    sc[sz(i)] = gamma[i] * rstd[i];
    sc[sz(c + i)] = beta[i] - mean[i] * sc[sz(i)];
    const double unbiased = rows > 1 ? ssd[i] / (n - 1.0) : var;
    running_mean[i] = static_cast<float>((1.0 - momentum) * running_mean[i] + momentum * static_cast<double>(mean[i]));
    running_var[i] = static_cast<float>((1.0 - momentum) * running_var[i] + momentum * unbiased);
  }
  apply_rows(t, y, x, sc.data(), sc.data() + c, res, relu, rows, c);
}

void batchnorm_forward_eval(float* y, float* mean, float* rstd, const float* running_mean,
                            const float* running_var, const float* x, const float* gamma,
                            const float* beta, const float* res, bool relu, int64_t rows, int c,
                            float eps, const Table& k) {
  check_bn(rows, c, "batchnorm_forward_eval");
  std::vector<float>& sc = *detail::thread_scratch<3, std::vector<float>>(1);
  sc.resize(sz(2) * sz(c));
  for (int i = 0; i < c; ++i) {
    mean[i] = running_mean[i];
    rstd[i] = static_cast<float>(1.0 / std::sqrt(static_cast<double>(running_var[i]) + eps));
    sc[sz(i)] = gamma[i] * rstd[i];
    sc[sz(c + i)] = beta[i] - mean[i] * sc[sz(i)];
  }
  apply_rows(res_table(k), y, x, sc.data(), sc.data() + c, res, relu, rows, c);
}

void batchnorm_backward(float* dx, float* dres, float* dgamma, float* dbeta, const float* dy,
                        const float* y, const float* x, const float* mean, const float* rstd,
                        const float* gamma, bool relu, bool training, int64_t rows, int c,
                        const Table& k) {
  check_bn(rows, c, "batchnorm_backward");
  const ResTable& t = res_table(k);
  // One pass for both sums: each chunk's partial holds (sdz, sdzx).
  std::vector<double>& s = *detail::thread_scratch<2, std::vector<double>>(1);
  s.assign(sz(2) * sz(c), 0.0);
  chunked_sums(s.data(), 2 * c, rows, [&](double* p, int64_t r0, int64_t r1) {
    t.bn_bwd_sums(p, p + c, dres, dy, y, x, mean, relu, r0, r1, c);
  });
  const double* sdz = s.data();
  const double* sdzx = sdz + c;
  std::vector<float>& co = *detail::thread_scratch<3, std::vector<float>>(1);
  co.resize(sz(3) * sz(c));
  const double n = static_cast<double>(rows);
  for (int i = 0; i < c; ++i) {
    const double r = rstd[i], g = gamma[i];
    dgamma[i] += static_cast<float>(sdzx[i] * r);
    dbeta[i] += static_cast<float>(sdz[i]);
    co[sz(i)] = static_cast<float>(g * r);
    co[sz(c + i)] = training ? static_cast<float>(-g * r * r * r * sdzx[i] / n) : 0.0f;
    co[sz(2 * c + i)] = training ? static_cast<float>(-g * r * sdz[i] / n) : 0.0f;
  }
  tbb::parallel_for(tbb::blocked_range<int64_t>(0, rows, kBnRows), [&](const tbb::blocked_range<int64_t>& r) {
    t.bn_bwd_apply(dx, dy, y, x, mean, co.data(), co.data() + c, co.data() + 2 * c, relu, r.begin(),
                   r.end(), c);
  });
}

// ---- pooling ------------------------------------------------------------------------------

namespace {
// One window pixel xi (C) into the running max yo / arg ao (C): replace on a strictly larger
// value or a NaN (xi != xi), branch-free so the compiler vectorises it (restrict: no aliasing).
void maxpool_merge(float* __restrict yo, int32_t* __restrict ao, const float* __restrict xi,
                   int32_t idx, int c) {
  for (int i = 0; i < c; ++i) {
    const float v = xi[i];
    const bool take = v > yo[i] || v != v;
    yo[i] = take ? v : yo[i];
    ao[i] = take ? idx : ao[i];
  }
}
}  // namespace

void maxpool3x3s2_forward(float* y, int32_t* arg, const float* x, int batch, int h, int w, int c) {
  if (batch < 1 || h < 1 || w < 1 || c < 1) throw Error("maxpool3x3s2_forward: empty shape");
  const int oh = (h - 1) / 2 + 1, ow = (w - 1) / 2 + 1;
  tbb::parallel_for(0, batch, [&](int b) {
    const float* xb = x + sz(b) * sz(h) * sz(w) * sz(c);
    for (int oy = 0; oy < oh; ++oy) {
      for (int ox = 0; ox < ow; ++ox) {
        const size_t o = ((sz(b) * sz(oh) + sz(oy)) * sz(ow) + sz(ox)) * sz(c);
        float* yo = y + o;
        int32_t* ao = arg + o;
        // PyTorch's CPU kernel: start at -inf with the window's first pixel, replace on a
        // strictly larger value or a NaN (so the first of equal values wins, NaN propagates).
        const int y0 = std::max(0, 2 * oy - 1), x0 = std::max(0, 2 * ox - 1);
        for (int i = 0; i < c; ++i) {
          yo[i] = -std::numeric_limits<float>::infinity();
          ao[i] = y0 * w + x0;
        }
        for (int iy = y0; iy < std::min(h, 2 * oy + 2); ++iy) {
          for (int ix = x0; ix < std::min(w, 2 * ox + 2); ++ix) {
            maxpool_merge(yo, ao, xb + (sz(iy) * sz(w) + sz(ix)) * sz(c), iy * w + ix, c);
          }
        }
      }
    }
  });
}

void maxpool3x3s2_backward(float* dx, const float* dy, const int32_t* arg, int batch, int h, int w,
                           int c) {
  const int oh = (h - 1) / 2 + 1, ow = (w - 1) / 2 + 1;
  tbb::parallel_for(0, batch, [&](int b) {
    float* db = dx + sz(b) * sz(h) * sz(w) * sz(c);
    std::memset(db, 0, sz(h) * sz(w) * sz(c) * sizeof(float));
    const size_t o0 = sz(b) * sz(oh) * sz(ow) * sz(c);
    for (size_t p = 0; p < sz(oh) * sz(ow); ++p) {
      for (int i = 0; i < c; ++i) {
        const size_t o = o0 + p * sz(c) + sz(i);
        db[sz(arg[o]) * sz(c) + sz(i)] += dy[o];
      }
    }
  });
}

void avgpool_forward(float* y, const float* x, int batch, int hw, int c) {
  if (batch < 1 || hw < 1 || c < 1) throw Error("avgpool_forward: empty shape");
  tbb::parallel_for(0, batch, [&](int b) {
    float* yb = y + sz(b) * sz(c);
    std::fill(yb, yb + c, 0.0f);
    const float* xb = x + sz(b) * sz(hw) * sz(c);
    for (int p = 0; p < hw; ++p) {
      for (int i = 0; i < c; ++i) yb[i] += xb[sz(p) * sz(c) + sz(i)];
    }
    const float n = static_cast<float>(hw);
    for (int i = 0; i < c; ++i) yb[i] /= n;
  });
}

void avgpool_backward(float* dx, const float* dy, int batch, int hw, int c) {
  tbb::parallel_for(0, batch, [&](int b) {
    const float n = static_cast<float>(hw);
    for (int p = 0; p < hw; ++p) {
      for (int i = 0; i < c; ++i) dx[(sz(b) * sz(hw) + sz(p)) * sz(c) + sz(i)] = dy[sz(b) * sz(c) + sz(i)] / n;
    }
  });
}

}  // namespace hands::kernels
