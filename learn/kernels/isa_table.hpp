// The per-ISA function table: plain structs and declarations only. This header is included by
// the translation units compiled with AVX2 / AVX-512 flags, so it must not define any inline
// function (an inline function emitted there could be picked by the linker for baseline code).
#pragma once
#include <cstddef>
#include <cstdint>

namespace hands::kernels {

// avx512bf16: the AVX-512 table with a bf16-input convolution (opt-in, never picked by CPUID).
enum class Isa { reference, avx2, avx512, avx512bf16 };

// One 3x3 valid (no padding) convolution over one channels-last image. Output size is
// oh = (ih - 3) / stride + 1, ow = (iw - 3) / stride + 1.
struct Conv3x3Dims {
  int ih, iw;   // input height, width
  int cin;      // input channels
  int cout;     // output channels
  int stride;   // 1 or 2
  int oh, ow;   // output height, width (filled by make_conv3x3_dims)
};

// Adam hyperparameters and the two bias-correction terms of the current step.
struct AdamStep {
  float lr, beta1, beta2, eps;
  float one_minus_beta1, one_minus_beta2;  // computed in double, as PyTorch's Python floats
  float step_size;   // lr / (1 - beta1^t)
  float bc2_sqrt;   // sqrt(1 - beta2^t)
};

// Microkernels one ISA provides. Every pointer argument carries its shape; outputs come first.
struct Table {
  Isa isa;
  const char* name;
  // out (rows oy0..oy1 of (OH, OW, Cout)) = [relu](conv(in (IH, IW, Cin), w (3, 3, Cin, Cout))
  // + bias (Cout)); `bias` may be null (zero). `out` points at row 0 of the image.
  void (*conv3x3_fwd)(float* out, const float* in, const float* w, const float* bias,
                      const Conv3x3Dims& d, int oy0, int oy1, bool relu);
  // dw (3, 3, Cin, Cout) += sum over pixels of in (IH, IW, Cin) x dout (OH, OW, Cout);
  // db (Cout) += sum over pixels of dout (db may be null).
  void (*conv3x3_wgrad)(float* dw, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d);
  // One Adam step over a flat buffer: p (n), m (n), v (n) updated in place from g (n).
  void (*adam)(float* p, float* m, float* v, const float* g, size_t n, const AdamStep& s);
  // y (rows, n) = x (rows, k) . w (n, k)^T + b (n); b may be null.
  void (*linear_fwd)(float* y, const float* x, const float* w, const float* b, int rows, int k,
                     int n);
  // dx (rows, k) = dy (rows, n) . w (n, k)  (overwrites).
  void (*linear_bwd_input)(float* dx, const float* dy, const float* w, int rows, int k, int n);
  // dw (n, k)[:, col0:col0+cols] += dy (rows, n)^T . x (rows, k)[:, col0:col0+cols].
  void (*linear_bwd_weight)(float* dw, const float* dy, const float* x, int rows, int k, int n,
                            int col0, int cols);
  // out (n) = in (n) / 255 - 0.5 (IEEE division, so every ISA gives the same floats).
  void (*u8_to_centered)(float* out, const uint8_t* in, size_t n);
  // Runs `iters` iterations of independent FMA chains (VDPBF16PS for avx512bf16); returns the
  // flops executed.
  double (*fma_peak)(int64_t iters);
};

// Filled by each ISA's translation unit.
void fill_reference_table(Table& t);
void fill_avx2_table(Table& t);
void fill_avx512_table(Table& t);
void fill_avx512bf16_table(Table& t);

}  // namespace hands::kernels
