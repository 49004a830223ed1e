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
};

void fill_res_reference(ResTable& t);
void fill_res_avx2(ResTable& t);
void fill_res_avx512(ResTable& t);

}  // namespace hands::kernels
