// Threaded drivers of the 3x3 convolutions: split the batch (and output rows) over oneTBB tasks,
// call the table's per-image microkernels, and reduce weight-gradient partials in a fixed order.
// bf16: weights are packed to pairs once per call on the calling thread; each task converts the
// input rows (forward), dout rows (input gradient) or sample pairs (weight gradient) it reads
// into per-thread scratch just before its microkernel uses them.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cstdlib>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "core/error.hpp"
#include "learn/kernels/driver_util.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/kernels/profile.hpp"

namespace hands::kernels {
namespace {

constexpr int kRowBlock = 4;  // output rows per forward / input-gradient task
// bf16: more rows per task, so fewer input rows are converted twice (measured +2-4%).
constexpr int kRowBlockBf16 = 8;
// bf16 weight gradient: output rows packed (and their successors prefetched) at a time.
constexpr int kWgradBand = 8;

using detail::round16;

float* thread_scratch(size_t n) { return detail::thread_scratch<0, float>(n); }

size_t image_size(int h, int w, int c) { return static_cast<size_t>(h) * w * c; }

// Every driver starts here: a batch and dims as make_conv3x3_dims builds them.
void check_batch(int batch, const char* what, const Conv3x3Dims& d) {
  if (batch < 1) throw Error(std::string(what) + ": batch must be >= 1");
  if ((d.stride != 1 && d.stride != 2) || d.ih < 3 || d.iw < 3 || d.cin < 1 || d.cout < 1 ||
      d.oh != (d.ih - 3) / d.stride + 1 || d.ow != (d.iw - 3) / d.stride + 1) {
    throw Error(std::string(what) +
                ": inconsistent Conv3x3Dims (build them with make_conv3x3_dims)");
  }
}

}  // namespace

Conv3x3Dims make_conv3x3_dims(int ih, int iw, int cin, int cout, int stride) {
  if (stride != 1 && stride != 2) throw Error("conv3x3: stride must be 1 or 2");
  if (ih < 3 || iw < 3) throw Error("conv3x3: input must be at least 3x3");
  if (cin < 1 || cout < 1) throw Error("conv3x3: channel counts must be >= 1");
  return {ih, iw, cin, cout, stride, (ih - 3) / stride + 1, (iw - 3) / stride + 1};
}

ConvWorkspace::ConvWorkspace(const Conv3x3Dims& d, int max_batch)
    : wt_(static_cast<size_t>(9) * d.cin * d.cout), max_batch_(max_batch) {
  const size_t nw = static_cast<size_t>(d.cin) * d.cout;
  size_t n = static_cast<size_t>((max_batch + kWgradChunk - 1) / kWgradChunk) * (9 * nw + d.cout);
  if (d.stride == 1) {
    n = std::max(n, static_cast<size_t>((max_batch + kWinoWgradChunk - 1) / kWinoWgradChunk) *
                        (36 * nw + d.cout));
  }
  partials_.resize(n);
}

namespace {

// profile.hpp cpu sections: bf16 conversion / packing of weights and of activations.
constexpr const char* kProfWeights = "bf16 convert weights";
constexpr const char* kProfActs = "bf16 convert activations";

// Readable elements a bf16 microkernel may touch past the input rows it is given.
size_t bf16_slack(const Conv3x3Dims& d) { return static_cast<size_t>(16) * d.stride * d.cin + 64; }

// The packed bf16 weight pairs (3, KP, COUTP) of w (3, 3, Cin, Cout) (isa_table.hpp).
std::vector<uint32_t> pack_weights(const float* w, const Conv3x3Dims& d, const Table& k) {
  const profile::Scope timer(kProfWeights, true);
  const int run = 3 * d.cin, pairs = (run + 1) / 2;
  const size_t kp = round16(static_cast<size_t>(pairs)), coutp = round16(static_cast<size_t>(d.cout));
  std::vector<uint32_t> wp(3 * kp * coutp, 0u);
  for (int ky = 0; ky < 3; ++ky) {
    for (int t = 0; t < pairs; ++t) {
      const float* lo = w + (static_cast<size_t>(ky) * run + 2 * t) * d.cout;
      const float* hi = 2 * t + 1 < run ? lo + d.cout : nullptr;
      k.pack_pairs(wp.data() + (ky * kp + t) * coutp, lo, hi, static_cast<size_t>(d.cout));
    }
  }
  return wp;
}

// One bf16 forward row block into out (fp32, or bf16: the bf16-output entry, else the fp32 one
// into scratch rounded with to_bf16, the same bits).
inline void fwd_bf16_block(float* out, const uint16_t* in, const uint32_t* wp, const float* bias,
                           const Conv3x3Dims& d, int rows, bool relu, const Table& k) {
  k.conv3x3_fwd_bf16(out, in, wp, bias, d, rows, relu);
}
inline void fwd_bf16_block(uint16_t* out, const uint16_t* in, const uint32_t* wp,
                           const float* bias, const Conv3x3Dims& d, int rows, bool relu,
                           const Table& k) {
  if (k.conv3x3_fwd_bf16_out) {
    k.conv3x3_fwd_bf16_out(out, in, wp, bias, d, rows, relu);
    return;
  }
  const size_t n = static_cast<size_t>(rows) * d.ow * d.cout;
  float* tmp = detail::thread_scratch<5, float>(n);
  k.conv3x3_fwd_bf16(tmp, in, wp, bias, d, rows, relu);
  k.to_bf16(out, tmp, n);
}

// The bf16 forward: `convert(dst, src, n)` turns n input values (float or uint8) into bf16; a
// bf16 input (Pixel = uint16_t) is read in place (its buffer carries the slack).
template <class Out, class Pixel, class Convert>
void forward_bf16(Out* out, const Pixel* in, const float* w, const float* bias,
                  const Conv3x3Dims& d, int batch, bool relu, const Table& k, Convert convert) {
  const std::vector<uint32_t> wp = pack_weights(w, d, k);
  const int blocks = (d.oh + kRowBlockBf16 - 1) / kRowBlockBf16;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  const size_t row = image_size(1, d.iw, d.cin), slack = bf16_slack(d);
  tbb::parallel_for(tbb::blocked_range<int>(0, batch * blocks), [&](const tbb::blocked_range<int>& r) {
    for (int t = r.begin(); t < r.end(); ++t) {
      const int b = t / blocks, oy0 = (t % blocks) * kRowBlockBf16;
      const int oy1 = std::min(oy0 + kRowBlockBf16, d.oh);
      const int iy0 = oy0 * d.stride, iy1 = (oy1 - 1) * d.stride + 3;
      const uint16_t* src;
      if constexpr (std::is_same_v<Pixel, uint16_t>) {
        (void)convert;
        (void)slack;
        src = in + b * isz + iy0 * row;
      } else {
        const size_t n = static_cast<size_t>(iy1 - iy0) * row;
        uint16_t* buf = detail::thread_scratch<1, uint16_t>(n + slack);
        {
          const profile::Scope timer(kProfActs, true);
          convert(buf, in + b * isz + iy0 * row, n);
          std::memset(buf + n, 0, sizeof(uint16_t) * slack);
        }
        src = buf;
      }
      fwd_bf16_block(out + b * osz + static_cast<size_t>(oy0) * d.ow * d.cout, src, wp.data(),
                     bias, d, oy1 - oy0, relu, k);
    }
  });
}

}  // namespace

void conv3x3_forward(float* out, const float* in, const float* w, const float* bias,
                     const Conv3x3Dims& d, int batch, bool relu, const Table& k, Precision p,
                     ConvAlgo a) {
  check_batch(batch, "conv3x3_forward", d);
  if (uses_winograd(a, d, p)) {
    if (p == Precision::bf16) {
      detail::winograd_forward_bf16(out, nullptr, in, nullptr, w, bias, d, batch, relu, k, a);
    } else {
      detail::winograd_forward(out, in, w, bias, d, batch, relu, k, a);
    }
    return;
  }
  if (p == Precision::bf16) {
    detail::require_bf16(k, "conv3x3_forward");
    forward_bf16(out, in, w, bias, d, batch, relu, k,
                 [&k](uint16_t* dst, const float* src, size_t n) { k.to_bf16(dst, src, n); });
    return;
  }
  const int blocks = (d.oh + kRowBlock - 1) / kRowBlock;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  tbb::parallel_for(tbb::blocked_range<int>(0, batch * blocks), [&](const tbb::blocked_range<int>& r) {
    for (int t = r.begin(); t < r.end(); ++t) {
      const int b = t / blocks, oy0 = (t % blocks) * kRowBlock;
      const int oy1 = std::min(oy0 + kRowBlock, d.oh);
      k.conv3x3_fwd(out + b * osz, in + b * isz, w, bias, d, oy0, oy1, relu);
    }
  });
}

void conv3x3_forward_u8(float* out, const uint8_t* in, const float* w, const float* bias,
                        const Conv3x3Dims& d, int batch, bool relu, const Table& k, Precision p) {
  check_batch(batch, "conv3x3_forward_u8", d);
  if (p == Precision::bf16) {
    detail::require_bf16(k, "conv3x3_forward_u8");
    forward_bf16(out, in, w, bias, d, batch, relu, k,
                 [&k](uint16_t* dst, const uint8_t* src, size_t n) { k.u8_to_bf16(dst, src, n); });
    return;
  }
  const int blocks = (d.oh + kRowBlock - 1) / kRowBlock;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  const size_t row = image_size(1, d.iw, d.cin);
  tbb::parallel_for(tbb::blocked_range<int>(0, batch * blocks), [&](const tbb::blocked_range<int>& r) {
    for (int t = r.begin(); t < r.end(); ++t) {
      const int b = t / blocks, oy0 = (t % blocks) * kRowBlock;
      const int oy1 = std::min(oy0 + kRowBlock, d.oh);
      // Normalise just the input rows this block reads, then run the float microkernel on them.
      const int iy0 = oy0 * d.stride, iy1 = (oy1 - 1) * d.stride + 3;
      float* buf = thread_scratch(static_cast<size_t>(iy1 - iy0) * row);
      k.u8_to_centered(buf, in + b * isz + iy0 * row, static_cast<size_t>(iy1 - iy0) * row);
      k.conv3x3_fwd(out + b * osz + static_cast<size_t>(oy0) * d.ow * d.cout, buf, w, bias, d, 0,
                    oy1 - oy0, relu);
    }
  });
}

namespace {

// The input gradient, optionally with the layer below's ReLU mask applied per task.
void backward_input(float* din, const float* dout, const float* w, const Conv3x3Dims& d,
                    int batch, ConvWorkspace& ws, const Table& k, Precision p, ConvAlgo a,
                    const detail::ReluMask& mask) {
  if (uses_winograd(a, d, p, ConvOp::backward_input)) {
    if (p == Precision::bf16) {
      detail::winograd_backward_input_bf16(din, dout, w, d, batch, ws, k, a, mask);
    } else {
      detail::winograd_backward_input(din, dout, w, d, batch, ws, k, a, mask);
    }
    return;
  }
  const bool bf16 = p == Precision::bf16;
  if (bf16) detail::require_bf16(k, "conv3x3_backward_input");
  // din is the valid correlation of dout, zero-padded by 2 (and zero-dilated by the stride),
  // with the flipped, transposed kernel wt (3, 3, Cout, Cin): the forward microkernel does it.
  float* wt = ws.wt();
  detail::flip_transpose_3x3(wt, w, d);
  const Conv3x3Dims dp{d.ih + 2, d.iw + 2, d.cout, d.cin, 1, d.ih, d.iw};
  const std::vector<uint32_t> wp = bf16 ? pack_weights(wt, dp, k) : std::vector<uint32_t>();
  const int rb = bf16 ? kRowBlockBf16 : kRowBlock;
  const int blocks = (d.ih + rb - 1) / rb;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  const size_t prow = image_size(1, dp.iw, d.cout), slack = bf16_slack(dp);
  tbb::parallel_for(tbb::blocked_range<int>(0, batch * blocks), [&](const tbb::blocked_range<int>& r) {
    for (int t = r.begin(); t < r.end(); ++t) {
      const int b = t / blocks, r0 = (t % blocks) * rb;
      const int r1 = std::min(r0 + rb, d.ih);
      // Padded rows r0 .. r1 + 2 of the padded, dilated dout.
      const int np = r1 - r0 + 2;
      const float* g = dout + b * osz;
      float* dst_din = din + b * isz + static_cast<size_t>(r0) * d.iw * d.cin;
      if (bf16) {
        uint16_t* strip = detail::thread_scratch<1, uint16_t>(np * prow + slack);
        {
          const profile::Scope timer(kProfActs, true);
          // Stride 1 writes every row's interior: zero only the 2-pixel borders, the rows outside
          // dout and the slack. Stride 2 (zero dilation between pixels) zeroes everything.
          const bool dense = d.stride == 1;
          if (!dense) std::memset(strip, 0, sizeof(uint16_t) * np * prow);
          std::memset(strip + np * prow, 0, sizeof(uint16_t) * slack);
          const size_t border = static_cast<size_t>(2) * d.cout, interior = static_cast<size_t>(d.ow) * d.cout;
          for (int j = 0; j < np; ++j) {
            const int q = r0 + j - 2;
            uint16_t* row_j = strip + j * prow;
            if (q < 0 || q % d.stride != 0 || q / d.stride >= d.oh) {
              if (dense) std::memset(row_j, 0, sizeof(uint16_t) * prow);
              continue;
            }
            const float* src = g + static_cast<size_t>(q / d.stride) * d.ow * d.cout;
            uint16_t* dst = row_j + border;
            if (dense) {
              std::memset(row_j, 0, sizeof(uint16_t) * border);
              std::memset(dst + interior, 0, sizeof(uint16_t) * (prow - border - interior));
              k.to_bf16(dst, src, interior);
            } else {
              for (int ox = 0; ox < d.ow; ++ox) {
                k.to_bf16(dst + static_cast<size_t>(ox) * d.stride * d.cout, src + ox * d.cout,
                          static_cast<size_t>(d.cout));
              }
            }
          }
        }
        k.conv3x3_fwd_bf16(dst_din, strip, wp.data(), nullptr, dp, r1 - r0, false);
        mask.apply(din, b * isz + static_cast<size_t>(r0) * d.iw * d.cin,
                   static_cast<size_t>(r1 - r0) * d.iw * d.cin);
        continue;
      }
      float* strip = thread_scratch(static_cast<size_t>(np) * prow);
      std::memset(strip, 0, sizeof(float) * np * prow);
      for (int j = 0; j < np; ++j) {
        const int q = r0 + j - 2;
        if (q < 0 || q % d.stride != 0 || q / d.stride >= d.oh) continue;
        const float* src = g + static_cast<size_t>(q / d.stride) * d.ow * d.cout;
        float* dst = strip + j * prow;
        for (int ox = 0; ox < d.ow; ++ox) {
          std::memcpy(dst + static_cast<size_t>(2 + ox * d.stride) * d.cout, src + ox * d.cout,
                      sizeof(float) * d.cout);
        }
      }
      k.conv3x3_fwd(dst_din, strip, wt, nullptr, dp, 0, r1 - r0, false);
      mask.apply(din, b * isz + static_cast<size_t>(r0) * d.iw * d.cin,
                 static_cast<size_t>(r1 - r0) * d.iw * d.cin);
    }
  });
}

std::atomic<int>& fused_relu_state() {
  static std::atomic<int> state{[] {
    // Off by default: measured no faster (bench_update BM_UpdateFusedRelu, README).
    const char* env = std::getenv("HANDS_FUSED_RELU");
    if (!env || !*env) return 0;
    const std::string v = env;
    if (v != "0" && v != "1") throw Error("HANDS_FUSED_RELU: expected 0 or 1, got '" + v + "'");
    return v == "1" ? 1 : 0;
  }()};
  return state;
}

}  // namespace

bool fused_relu_backward() { return fused_relu_state().load(std::memory_order_relaxed) != 0; }
void set_fused_relu_backward(bool on) {
  fused_relu_state().store(on ? 1 : 0, std::memory_order_relaxed);
}

void conv3x3_backward_input(float* din, const float* dout, const float* w, const Conv3x3Dims& d,
                            int batch, ConvWorkspace& ws, const Table& k, Precision p,
                            ConvAlgo a) {
  check_batch(batch, "conv3x3_backward_input", d);
  backward_input(din, dout, w, d, batch, ws, k, p, a, {});
}

void conv3x3_backward_input_relu(float* din, const float* dout, const float* w, const float* y,
                                 const uint16_t* y16, const Conv3x3Dims& d, int batch,
                                 ConvWorkspace& ws, const Table& k, Precision p, ConvAlgo a) {
  check_batch(batch, "conv3x3_backward_input_relu", d);
  if ((y == nullptr) == (y16 == nullptr)) {
    throw Error("conv3x3_backward_input_relu: give exactly one of y (fp32) and y16 (bf16)");
  }
  detail::ReluMask mask;
  mask.y = y;
  mask.y16 = y16;
  backward_input(din, dout, w, d, batch, ws, k, p, a, mask);
}

namespace {

// Sums the chunk partials into dw / db in chunk order (fixed, thread-independent).
void reduce_partials(float* dw, float* db, const float* partials, int chunks,
                     const Conv3x3Dims& d) {
  const size_t nw = static_cast<size_t>(9) * d.cin * d.cout, stride = nw + d.cout;
  constexpr size_t kBlock = 1024;
  const size_t nblocks = (stride + kBlock - 1) / kBlock;
  tbb::parallel_for(size_t{0}, nblocks, [&](size_t blk) {
    const size_t j0 = blk * kBlock, j1 = std::min(stride, j0 + kBlock);
    for (size_t j = j0; j < j1; ++j) {
      float acc = partials[j];
      for (int c = 1; c < chunks; ++c) acc += partials[c * stride + j];
      if (j < nw) {
        dw[j] += acc;
      } else if (db) {
        db[j - nw] += acc;
      }
    }
  });
}

template <class Pixel, class Prepare>
void wgrad_driver(float* dw, float* db, const Pixel* in, const float* dout, const Conv3x3Dims& d,
                  int batch, ConvWorkspace& ws, const Table& k, Prepare prepare) {
  check_batch(batch, "conv3x3_backward_weight", d);
  if (batch > ws.max_batch()) throw Error("conv3x3_backward_weight: batch exceeds workspace");
  const int chunks = (batch + kWgradChunk - 1) / kWgradChunk;
  const size_t nw = static_cast<size_t>(9) * d.cin * d.cout, stride = nw + d.cout;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  float* partials = ws.partials();
  tbb::parallel_for(0, chunks, [&](int c) {
    float* p = partials + c * stride;
    std::memset(p, 0, sizeof(float) * stride);
    const int b1 = std::min(batch, (c + 1) * kWgradChunk);
    for (int b = c * kWgradChunk; b < b1; ++b) {
      k.conv3x3_wgrad(p, p + nw, prepare(in + b * isz, isz), dout + b * osz, d);
    }
  });
  reduce_partials(dw, db, partials, chunks, d);
}

// bf16: the chunk's samples two at a time, interleaved into pairs (the reduction runs over
// samples and pixels), kWgradBand output rows at a time: `pack` builds the input pairs of the
// band's input rows (hi null: zeros for an odd last sample), the dout pairs follow, and the next
// band's fp32 / uint8 rows are prefetched before the band is computed (packing is a pass over
// memory that the microkernel would otherwise wait for: measured +10-15% at batch 64).
// db is summed in fp32 from the fp32 dout, per sample in pixel order.
template <class Pixel, class Pack>
void wgrad_driver_bf16(float* dw, float* db, const Pixel* in, const float* dout,
                       const Conv3x3Dims& d, int batch, ConvWorkspace& ws, const Table& k,
                       Pack pack) {
  check_batch(batch, "conv3x3_backward_weight", d);
  detail::require_bf16(k, "conv3x3_backward_weight");
  if (batch > ws.max_batch()) throw Error("conv3x3_backward_weight: batch exceeds workspace");
  const int chunks = (batch + kWgradChunk - 1) / kWgradChunk;
  const size_t nw = static_cast<size_t>(9) * d.cin * d.cout, stride = nw + d.cout;
  const size_t isz = image_size(d.ih, d.iw, d.cin), osz = image_size(d.oh, d.ow, d.cout);
  const size_t row = image_size(1, d.iw, d.cin), orow = image_size(1, d.ow, d.cout);
  const size_t slack = bf16_slack(d);
  const int band_in_rows = (kWgradBand - 1) * d.stride + 3;
  const size_t nscratch = round16(static_cast<size_t>(d.cout)) * kWgradBand * round16(static_cast<size_t>(d.ow));
  // Input rows [iy0, iy1) and output rows [oy0, oy1) of output band oy0.
  auto band = [&](int oy0, int& oy1, int& iy0, int& iy1) {
    oy1 = std::min(oy0 + kWgradBand, d.oh);
    iy0 = oy0 * d.stride;
    iy1 = (oy1 - 1) * d.stride + 3;
  };
  float* partials = ws.partials();
  tbb::parallel_for(0, chunks, [&](int c) {
    float* p = partials + c * stride;
    std::memset(p, 0, sizeof(float) * stride);
    uint32_t* xin = detail::thread_scratch<2, uint32_t>(band_in_rows * row + slack);
    uint32_t* gout = detail::thread_scratch<3, uint32_t>(kWgradBand * orow);
    uint32_t* scratch = detail::thread_scratch<4, uint32_t>(nscratch);
    const int b1 = std::min(batch, (c + 1) * kWgradChunk);
    for (int b = c * kWgradChunk; b < b1; b += 2) {
      const bool two = b + 1 < b1;
      const Pixel* in0 = in + b * isz;
      const Pixel* in1 = two ? in0 + isz : nullptr;
      const float* g0 = dout + b * osz;
      const float* g1 = two ? g0 + osz : nullptr;
      for (int oy0 = 0; oy0 < d.oh; oy0 += kWgradBand) {
        int oy1, iy0, iy1;
        band(oy0, oy1, iy0, iy1);
        if (oy1 < d.oh) {  // the next band of this pair
          int ny1, jy0, jy1;
          band(oy1, ny1, jy0, jy1);
          for (int s = 0; s < (two ? 2 : 1); ++s) {
            detail::prefetch_l2(in0 + s * isz + static_cast<size_t>(iy1) * row, static_cast<size_t>(jy1 - iy1) * row);
            detail::prefetch_l2(g0 + s * osz + static_cast<size_t>(oy1) * orow, static_cast<size_t>(ny1 - oy1) * orow);
          }
        }
        {
          const profile::Scope timer(kProfActs, true);
          const size_t n_in = static_cast<size_t>(iy1 - iy0) * row;
          pack(xin, in0 + iy0 * row, in1 ? in1 + iy0 * row : nullptr, n_in);
          std::memset(xin + n_in, 0, sizeof(uint32_t) * slack);
          k.pack_pairs(gout, g0 + oy0 * orow, g1 ? g1 + oy0 * orow : nullptr,
                       static_cast<size_t>(oy1 - oy0) * orow);
        }
        Conv3x3Dims db_ = d;
        db_.ih = iy1 - iy0;
        db_.oh = oy1 - oy0;
        k.conv3x3_wgrad_bf16(p, xin, gout, db_, scratch);
      }
      k.sum_rows(p + nw, g0, static_cast<size_t>(d.oh) * d.ow, d.cout);
      if (two) k.sum_rows(p + nw, g1, static_cast<size_t>(d.oh) * d.ow, d.cout);
    }
  });
  reduce_partials(dw, db, partials, chunks, d);
}

}  // namespace

void conv3x3_backward_weight(float* dw, float* db, const float* in, const float* dout,
                             const Conv3x3Dims& d, int batch, ConvWorkspace& ws, const Table& k,
                             Precision p, ConvAlgo a) {
  if (uses_winograd(a, d, p, ConvOp::backward_weight)) {
    check_batch(batch, "conv3x3_backward_weight", d);
    detail::winograd_backward_weight(dw, db, in, dout, d, batch, ws, k, a);
    return;
  }
  if (p == Precision::bf16) {
    wgrad_driver_bf16(dw, db, in, dout, d, batch, ws, k,
                      [&k](uint32_t* dst, const float* lo, const float* hi, size_t n) {
                        k.pack_pairs(dst, lo, hi, n);
                      });
    return;
  }
  wgrad_driver(dw, db, in, dout, d, batch, ws, k, [](const float* x, size_t) { return x; });
}

void conv3x3_backward_weight_u8(float* dw, float* db, const uint8_t* in, const float* dout,
                                const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                const Table& k, Precision p) {
  if (p == Precision::bf16) {
    wgrad_driver_bf16(dw, db, in, dout, d, batch, ws, k,
                      [&k](uint32_t* dst, const uint8_t* lo, const uint8_t* hi, size_t n) {
                        k.pack_pairs_u8(dst, lo, hi, n);
                      });
    return;
  }
  wgrad_driver(dw, db, in, dout, d, batch, ws, k, [&k](const uint8_t* x, size_t n) {
    float* buf = thread_scratch(n);
    k.u8_to_centered(buf, x, n);
    return static_cast<const float*>(buf);
  });
}

// ---- the bf16 pipeline ----------------------------------------------------------------------

namespace {

std::atomic<int>& pipeline_state() {
  static std::atomic<int> state{[] {
    const char* env = std::getenv("HANDS_BF16_PIPELINE");
    if (!env || !*env) return 1;
    const std::string v = env;
    if (v != "0" && v != "1") {
      throw Error("HANDS_BF16_PIPELINE: expected 0 or 1, got '" + v + "'");
    }
    return v == "1" ? 1 : 0;
  }()};
  return state;
}

}  // namespace

bool bf16_pipeline() { return pipeline_state().load(std::memory_order_relaxed) != 0; }
void set_bf16_pipeline(bool on) { pipeline_state().store(on ? 1 : 0, std::memory_order_relaxed); }

size_t conv3x3_bf16_slack(const Conv3x3Dims& d) { return bf16_slack(d); }

void conv3x3_forward_u8_to_bf16(uint16_t* out, const uint8_t* in, const float* w,
                                const float* bias, const Conv3x3Dims& d, int batch, bool relu,
                                const Table& k) {
  check_batch(batch, "conv3x3_forward_u8_to_bf16", d);
  detail::require_bf16(k, "conv3x3_forward_u8_to_bf16");
  forward_bf16(out, in, w, bias, d, batch, relu, k,
               [&k](uint16_t* dst, const uint8_t* src, size_t n) { k.u8_to_bf16(dst, src, n); });
}

void conv3x3_forward_bf16_to_bf16(uint16_t* out, const uint16_t* in, const float* w,
                                  const float* bias, const Conv3x3Dims& d, int batch, bool relu,
                                  const Table& k, ConvAlgo a) {
  check_batch(batch, "conv3x3_forward_bf16_to_bf16", d);
  if (uses_winograd(a, d, Precision::bf16)) {
    detail::winograd_forward_bf16(nullptr, out, nullptr, in, w, bias, d, batch, relu, k, a);
    return;
  }
  detail::require_bf16(k, "conv3x3_forward_bf16_to_bf16");
  forward_bf16(out, in, w, bias, d, batch, relu, k, nullptr);
}

void conv3x3_forward_from_bf16(float* out, const uint16_t* in, const float* w, const float* bias,
                               const Conv3x3Dims& d, int batch, bool relu, const Table& k,
                               ConvAlgo a) {
  check_batch(batch, "conv3x3_forward_from_bf16", d);
  if (uses_winograd(a, d, Precision::bf16)) {
    detail::winograd_forward_bf16(out, nullptr, nullptr, in, w, bias, d, batch, relu, k, a);
    return;
  }
  detail::require_bf16(k, "conv3x3_forward_from_bf16");
  forward_bf16(out, in, w, bias, d, batch, relu, k, nullptr);
}

void conv3x3_backward_weight_from_bf16(float* dw, float* db, const uint16_t* in,
                                       const float* dout, const Conv3x3Dims& d, int batch,
                                       ConvWorkspace& ws, const Table& k) {
  // Pairs of bf16 values are a 16-bit interleave (no rounding): the same pairs pack_pairs makes
  // from the fp32 values these bf16 came from.
  wgrad_driver_bf16(dw, db, in, dout, d, batch, ws, k,
                    [](uint32_t* dst, const uint16_t* lo, const uint16_t* hi, size_t n) {
                      if (hi) {
                        for (size_t i = 0; i < n; ++i) dst[i] = uint32_t{lo[i]} | uint32_t{hi[i]} << 16;
                      } else {
                        for (size_t i = 0; i < n; ++i) dst[i] = lo[i];
                      }
                    });
}

}  // namespace hands::kernels
