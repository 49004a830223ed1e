// The kernels of the ResNet-18 policy (issue 16): K x K convolutions with zero padding and
// stride (7x7/2 pad 3, 3x3/1 and /2 pad 1, 1x1/2 pad 0), BatchNorm2d with an optional fused
// residual add and ReLU, max-pooling 3x3/2 pad 1 and global average pooling, over the same
// channels-last layout (B, H, W, C) as kernels.hpp.
//
// The convolutions and BatchNorm loops run on a per-ISA table (resnet_table.hpp) chosen from the
// process Table's isa (reference, avx2, avx512, avx512bf16; the amx table uses the avx512bf16
// entries). Threads split pixels, images or channels over a fixed partition that depends on the
// shapes only, and every reduction (weight gradient, BatchNorm statistics) sums fixed chunks'
// partials in a fixed order: bit-identical for any thread count.
//
// Precision: the convolutions take a Precision (default fp32). bf16 is kernels.hpp's scheme
// (both operands rounded to bf16, nearest even; fp32 sums; fp32 inputs, outputs, weights): the
// padding copy of the input rounds it to bf16 (image pairs for the weight gradient), dout is
// rounded once per call, the weights once per call. It needs a Table with bf16
// (kernels::bf16_supported: avx512bf16, amx), else throws hands::Error. BatchNorm, pooling and
// everything else stay fp32.
//
// Gradient convention as kernels.hpp: parameter gradients accumulate (+=), activation gradients
// are written (=).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "learn/kernels/kernels.hpp"
#include "learn/kernels/resnet_table.hpp"

namespace hands::kernels {

// Fills oh, ow, ihp, iwp; throws hands::Error for shapes the convolution cannot take.
ConvDims make_conv_dims(int ih, int iw, int cin, int cout, int k, int stride, int pad);
// The ResNet table for the process table `k` (its isa; amx -> avx512bf16). The reference table's
// bf16 entries are the scalar twins, reached only through the ResTable overloads below.
const ResTable& res_table(const Table& k = table());

// Scratch of the convolution drivers (padded images, pixel offsets, transposed weights,
// weight-gradient partials); grows to the largest call and is then reused, so one workspace
// can serve every convolution of a network (calls are sequential).
struct ResConvWorkspace {
  std::vector<float> pad, wt, partials;
  std::vector<int64_t> offs;
  // bf16: padded input (pad16, + kResBf16Slack), dout (g16), image pairs of the padded input
  // (pad32) and of dout (g32), weight pairs (wp).
  std::vector<uint16_t> pad16, g16;
  std::vector<uint32_t> pad32, g32, wp;
};

// out (B, OH, OW, Cout) = conv(in (B, IH, IW, Cin), w (K, K, Cin, Cout)), zero padding.
void conv_forward(float* out, const float* in, const float* w, const ConvDims& d, int batch,
                  ResConvWorkspace& ws, const Table& k = table(), Precision p = Precision::fp32);
// The same on uint8 pixels read as x / 255 (SB3's image preprocessing).
void conv_forward_u8(float* out, const uint8_t* in, const float* w, const ConvDims& d,
                     int batch, ResConvWorkspace& ws, const Table& k = table(),
                     Precision p = Precision::fp32);
// din (B, IH, IW, Cin) = the input gradient of dout (B, OH, OW, Cout) (overwrites).
void conv_backward_input(float* din, const float* dout, const float* w, const ConvDims& d,
                         int batch, ResConvWorkspace& ws, const Table& k = table(),
                         Precision p = Precision::fp32);
// dw (K, K, Cin, Cout) += the weight gradient from in (B, IH, IW, Cin) and dout.
void conv_backward_weight(float* dw, const float* in, const float* dout, const ConvDims& d,
                          int batch, ResConvWorkspace& ws, const Table& k = table(),
                          Precision p = Precision::fp32);
void conv_backward_weight_u8(float* dw, const uint8_t* in, const float* dout, const ConvDims& d,
                             int batch, ResConvWorkspace& ws, const Table& k = table(),
                             Precision p = Precision::fp32);
// The same five on an explicit ResNet table (tests: the scalar twins of the reference table);
// bf16 throws hands::Error if t has no bf16 entries.
void conv_forward(float* out, const float* in, const float* w, const ConvDims& d, int batch,
                  ResConvWorkspace& ws, const ResTable& t, Precision p);
void conv_forward_u8(float* out, const uint8_t* in, const float* w, const ConvDims& d,
                     int batch, ResConvWorkspace& ws, const ResTable& t, Precision p);
void conv_backward_input(float* din, const float* dout, const float* w, const ConvDims& d,
                         int batch, ResConvWorkspace& ws, const ResTable& t, Precision p);
void conv_backward_weight(float* dw, const float* in, const float* dout, const ConvDims& d,
                          int batch, ResConvWorkspace& ws, const ResTable& t, Precision p);
void conv_backward_weight_u8(float* dw, const uint8_t* in, const float* dout, const ConvDims& d,
                             int batch, ResConvWorkspace& ws, const ResTable& t, Precision p);
// Images per weight-gradient partial for (d, batch, p): a function of the shapes only (even in
// bf16: a partial owns whole image pairs).
int conv_wgrad_chunk(const ConvDims& d, int batch, Precision p = Precision::fp32);

// ---- BatchNorm2d over rows = B H W pixels of C channels (PyTorch semantics) ----------------

inline constexpr float kBatchNormEps = 1e-5f;
inline constexpr float kBatchNormMomentum = 0.1f;

// Training mode: y = [relu](gamma (x - mean) rstd + beta [+ res]) with the batch's mean and
// biased variance; saves mean (C), rstd (C); updates running_mean / running_var (C) with
// momentum (running_var from the unbiased variance, rows > 1). res may be null.
void batchnorm_forward_train(float* y, float* mean, float* rstd, float* running_mean,
                             float* running_var, const float* x, const float* gamma,
                             const float* beta, const float* res, bool relu, int64_t rows, int c,
                             float momentum = kBatchNormMomentum, float eps = kBatchNormEps,
                             const Table& k = table());
// Evaluation mode: the running statistics; mean (C) = running_mean, rstd (C) = 1 / sqrt(running
// var + eps) are written for batchnorm_backward.
void batchnorm_forward_eval(float* y, float* mean, float* rstd, const float* running_mean,
                            const float* running_var, const float* x, const float* gamma,
                            const float* beta, const float* res, bool relu, int64_t rows, int c,
                            float eps = kBatchNormEps, const Table& k = table());
// Given dy w.r.t. y and the forward's y, x, mean, rstd: dx (rows, C) written; dres (rows, C)
// written (the residual's gradient: dy through the ReLU) if not null; dgamma, dbeta (C) +=.
// `training` selects the batch-statistics backward (else the statistics are constants).
void batchnorm_backward(float* dx, float* dres, float* dgamma, float* dbeta, const float* dy,
                        const float* y, const float* x, const float* mean, const float* rstd,
                        const float* gamma, bool relu, bool training, int64_t rows, int c,
                        const Table& k = table());

// ---- pooling --------------------------------------------------------------------------------

// Max-pool 3x3, stride 2, pad 1 (padding never wins): (B, H, W, C) -> (B, OH, OW, C) with
// OH = (H - 1) / 2 + 1; arg (B, OH, OW, C) = the winning input pixel y * W + x (the first in
// (ky, kx) order among equal values, as PyTorch's CPU kernel).
void maxpool3x3s2_forward(float* y, int32_t* arg, const float* x, int batch, int h, int w, int c);
// dx (B, H, W, C) = dy routed to the winners (overwrites).
void maxpool3x3s2_backward(float* dx, const float* dy, const int32_t* arg, int batch, int h, int w,
                           int c);
// y (B, C) = mean over the hw pixels of x (B, hw, C) (adaptive average pooling to 1 x 1).
void avgpool_forward(float* y, const float* x, int batch, int hw, int c);
// dx (B, hw, C) = dy / hw (overwrites).
void avgpool_backward(float* dx, const float* dy, int batch, int hw, int c);

}  // namespace hands::kernels
