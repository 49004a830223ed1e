// The per-ISA microkernels of the ResNet layers (padded / strided convolutions of any square
// kernel, BatchNorm, pooling): plain structs and declarations only, because the AVX2 / AVX-512
// translation units include this header (no inline function may be defined here; see
// isa_table.hpp). The drivers in resnet_kernels.cpp pick the table of the process Isa.
#pragma once
#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {

// One K x K convolution with zero padding `pad` and stride `stride` over channels-last images,
// no bias (ResNet's convolutions have none). oh = (ih + 2 pad - k) / stride + 1, likewise ow.
// The microkernels work on the zero-padded input (B, IHP, IWP, Cin), ihp = ih + 2 pad.
struct ConvDims {
  int ih, iw, cin, cout, k, stride, pad;
  int oh, ow;    // filled by make_conv_dims
  int ihp, iwp;  // padded input height, width
};

// Output pixels are numbered q = (b OH + oy) OW + ox over the batch; offs[q] is the float
// offset of padded input pixel (b, oy stride, ox stride), the top-left tap of q's window.
struct ResTable {
  Isa isa;
  // out (q, Cout) for q in [q0, q1) (out points at pixel 0) = conv of the padded input inp with
  // w (K, K, Cin, Cout); output channels [co0, co1).
  void (*conv_fwd)(float* out, const float* inp, const int64_t* offs, const float* w,
                   const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1);
  // dinp (padded, B, IHP, IWP, Cin) += the input gradient of dout (q, Cout), q in [q0, q1),
  // input channels [ci0, ci1), through wt (K, K, Cout, Cin) (w transposed per tap).
  // One fixed order per task (the SIMD tiles: taps, then pixels); callers give each task whole
  // images so no two tasks touch one pixel.
  void (*conv_bwd_input)(float* dinp, const float* dout, const int64_t* offs, const float* wt,
                         const ConvDims& d, int64_t q0, int64_t q1, int ci0, int ci1);
  // dw (K, K, Cin, Cout)[..., co0:co1] += sum over q in [q0, q1) of padded input taps x dout
  // (q, Cout), q in increasing order per element.
  void (*conv_wgrad)(float* dw, const float* inp, const int64_t* offs, const float* dout,
                     const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1);
  // BatchNorm statistics of rows [r0, r1) of x (rows, C), in double, rows in order: sum (C) +=
  // x, ssd (C) += (x - mean)^2; either may be null (two passes: sums, then deviations).
  void (*bn_sums)(double* sum, double* ssd, const float* x, const float* mean, int64_t r0,
                  int64_t r1, int c);
  // y = [relu](x * scale + shift [+ res]) per row, rows [r0, r1) (res may be null).
  void (*bn_apply)(float* y, const float* x, const float* scale, const float* shift,
                   const float* res, bool relu, int64_t r0, int64_t r1, int c);
  // The backward's two reductions over rows [r0, r1): with dz = dy (y > 0 if relu, written to
  // dres when not null), sdz (C) += sum dz, sdzx (C) += sum dz (x - mean), in double.
  void (*bn_bwd_sums)(double* sdz, double* sdzx, float* dres, const float* dy, const float* y,
                      const float* x, const float* mean, bool relu, int64_t r0, int64_t r1,
                      int c);
  // dx = a dz + b (x - mean) + c0 per channel (a, b, c0 (C)), dz recomputed as above.
  void (*bn_bwd_apply)(float* dx, const float* dy, const float* y, const float* x,
                       const float* mean, const float* a, const float* b, const float* c0,
                       bool relu, int64_t r0, int64_t r1, int c);

  // ---- bf16 convolutions (null in the avx2 / avx512 tables) ----------------------------------
  // bf16 as kernels.hpp: both operands of every product rounded to bfloat16 (nearest even,
  // inputs below 2^-126 flushed to zero as VCVTNEPS2BF16 does), products summed in fp32, results
  // fp32. Formats as isa_table.hpp (bf16 = uint16_t, pair = uint32_t of two bf16 consecutive
  // along the reduction, low half first). The reference table's entries are the scalar twins
  // (the same formats and the same pair order, fp32 sums as one VDPBF16PS lane); the process
  // only runs bf16 on a Table with bf16 (kernels::bf16_supported), i.e. the avx512bf16 entries.
  //
  // dst (n) = bf16(src (n)); pairs dst (n) = (bf16(lo[i]), bf16(hi[i])), hi null means zeros.
  void (*to_bf16)(uint16_t* dst, const float* src, size_t n);
  void (*pack_pairs)(uint32_t* dst, const float* lo, const float* hi, size_t n);
  // conv_fwd on bf16: inp bf16 (B, IHP, IWP, Cin) padded, followed by >= kResBf16Slack readable
  // bf16; wp pairs (K, KP, Cout), KP = (K Cin + 1) / 2: wp[ky][t][co] = (w[ky][2t][co],
  // w[ky][2t + 1][co]) of w viewed as (K, K Cin, Cout), zero beyond K Cin. Pair t of a window
  // row reads inp at 2t, 2t + 1 of the row's run (an odd run's last pair reads one element past
  // it, multiplied by the zero weight).
  void (*conv_fwd_bf16)(float* out, const uint16_t* inp, const int64_t* offs, const uint32_t* wp,
                        const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1);
  // conv_bwd_input on bf16: dout bf16 (q, ldo), ldo = 2 COP, COP = (Cout + 1) / 2, zero beyond
  // Cout; wtp pairs (K K, COP, Cin): wtp[tap][t][ci] = (w[tap][ci][2t], w[tap][ci][2t + 1]),
  // zero beyond Cout. dinp fp32 as conv_bwd_input (+=, the same task rule).
  void (*conv_bwd_input_bf16)(float* dinp, const uint16_t* dout, const int64_t* offs,
                              const uint32_t* wtp, const ConvDims& d, int64_t q0, int64_t q1,
                              int ci0, int ci1);
  // conv_wgrad on image pairs: inp2 pairs (ceil(B / 2), IHP, IWP, Cin) = (image 2i, image 2i + 1)
  // per element (a missing last image is zeros); dout2 pairs (ceil(B / 2) OH OW, Cout) likewise;
  // q numbers the pixels of the image pairs and offs2[q] is the uint32 offset of q's window in
  // inp2 (the same formula as offs). dw += sum over q in [q0, q1) in increasing order.
  void (*conv_wgrad_bf16)(float* dw, const uint32_t* inp2, const int64_t* offs2,
                          const uint32_t* dout2, const ConvDims& d, int64_t q0, int64_t q1,
                          int co0, int co1);
};

// Readable bf16 the bf16 forward's input buffer must have after its last image.
inline constexpr size_t kResBf16Slack = 64;

void fill_res_reference(ResTable& t);
void fill_res_avx2(ResTable& t);
void fill_res_avx512(ResTable& t);
// The avx512 table plus its bf16 entries on VDPBF16PS (resnet_avx512bf16.cpp).
void fill_res_avx512bf16(ResTable& t);

}  // namespace hands::kernels
