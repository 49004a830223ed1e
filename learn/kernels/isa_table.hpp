// The per-ISA function table: plain structs and declarations only. This header is included by
// the translation units compiled with AVX2 / AVX-512 flags, so it must not define any inline
// function (an inline function emitted there could be picked by the linker for baseline code).
#pragma once
#include <cstddef>
#include <cstdint>

namespace hands::kernels {

// avx512bf16: the AVX-512 table (same fp32 entries) plus bf16 entries on VDPBF16PS.
// amx: the avx512bf16 table with its bf16 products on AMX tiles (TDPBF16PS).
enum class Isa { reference, avx2, avx512, avx512bf16, amx };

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
  // Runs `iters` iterations of independent fp32 FMA chains; returns the flops executed.
  double (*fma_peak)(int64_t iters);

  // ---- Winograd F(m x m, 3 x 3), stride 1, fp32 (winograd.hpp; m = 2: wino2_*, m = 4: wino4_*)
  // alpha = m + 2, A2 = alpha^2. u (A2, Cin, Cout): the transformed weights G w G^T per channel
  // pair (xi = xi1 alpha + xi2). Tiles are m x m output pixels; output tile (ty, tx) reads the
  // alpha x alpha input pixels from (ty m - pad, tx m - pad); pixels outside the image read as
  // zero and outputs beyond (OH, OW) are not written, so any size works (ragged edge tiles).
  //
  // Output tile rows [ty0, ty1) of one image: out (OH, OW, Cout) = [relu](conv(in (IH, IW, Cin)
  // zero-padded by `pad`, w) + bias); d.oh = d.ih + 2 pad - 2, d.ow = d.iw + 2 pad - 2 (pad 0:
  // the forward; pad 2 on dout with the flipped, transposed weights: the input gradient).
  // bias may be null. scratch: A2 T (Cin + Cout) floats, T = min(kWinoGroup, (ty1 - ty0) ceil(OW / m)).
  void (*wino2_fwd)(float* out, const float* in, const float* u, const float* bias,
                    const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch);
  void (*wino4_fwd)(float* out, const float* in, const float* u, const float* bias,
                    const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch);
  // One image's weight gradient in the transformed domain (pad 0): s (A2, Cin, Cout) += sum over
  // tiles of (B^T x B) (.) (A dout A^T) per channel pair, tiles in row-major order, in bands of
  // kWinoWgradBand tile rows; db (Cout) += sum of dout over pixels (db may be null). The caller
  // maps s back with G^T s G. scratch: A2 T (Cin + Cout) floats, T = kWinoWgradBand ceil(OW / m).
  void (*wino2_wgrad)(float* s, float* db, const float* in, const float* dout,
                      const Conv3x3Dims& d, float* scratch);
  void (*wino4_wgrad)(float* s, float* db, const float* in, const float* dout,
                      const Conv3x3Dims& d, float* scratch);

  // ---- bf16 entries (null in tables without bf16) ------------------------------------------
  // bf16 here means: every product's two operands rounded to bfloat16 (round to nearest even),
  // products summed in fp32, results fp32. Operand formats, shared by every ISA with bf16:
  //   bf16    uint16_t, the high half of the float's bits after rounding;
  //   pair    uint32_t holding two bf16 that are consecutive along the reduction (low half = the
  //           first): the "VNNI" layout VDPBF16PS and TDPBF16PS multiply. A pair array
  //           (K / 2, N) is B of a product A (M, K) . B (K, N).
  // R16(x), R32(x) below round x up to a multiple of 16 / 32. Where an entry asks for padding
  // ("zero to R32"), the padded elements must be readable and zero; "readable" padding only has
  // to hold finite values (it is multiplied by zeros or its results are discarded).
  //
  // dst (n) = bf16(src (n)); u8: bf16(in / 255 - 0.5) with the fp32 division of u8_to_centered.
  void (*to_bf16)(uint16_t* dst, const float* src, size_t n);
  void (*u8_to_bf16)(uint16_t* dst, const uint8_t* src, size_t n);
  // dst (n) pairs = (bf16(lo[i]), bf16(hi[i])); hi null means zeros.
  void (*pack_pairs)(uint32_t* dst, const float* lo, const float* hi, size_t n);
  void (*pack_pairs_u8)(uint32_t* dst, const uint8_t* lo, const uint8_t* hi, size_t n);
  // Output rows [0, rows) of a 3x3 convolution (out at output row 0 of the block) from bf16 input
  // rows (rows - 1) * stride + 3 of (IW, Cin) (in at the block's first input row), followed by at
  // least 16 * stride * Cin + 64 readable bf16. wp: pairs (3, KP, COUTP) with KP = R16((3 Cin +
  // 1) / 2), COUTP = R16(Cout): wp[ky][t][co] = (w[ky][2t][co], w[ky][2t + 1][co]) of the weight
  // viewed as (3, 3 Cin, Cout), zero beyond. bias may be null.
  void (*conv3x3_fwd_bf16)(float* out, const uint16_t* in, const uint32_t* wp, const float* bias,
                           const Conv3x3Dims& d, int rows, bool relu);
  // dw (3, 3, Cin, Cout) += the weight gradient of two samples at once: in pairs (IH, IW, Cin) =
  // (sample a, sample b) per element, followed by at least 16 * stride * Cin + 64 readable
  // pairs; dout pairs (OH, OW, Cout) likewise. scratch: COUTP * OH * R16(OW) pairs (AMX). No db.
  void (*conv3x3_wgrad_bf16)(float* dw, const uint32_t* in, const uint32_t* dout,
                             const Conv3x3Dims& d, uint32_t* scratch);
  // y (rows, n) += x (rows, :k) . w (n, :k)^T; k a multiple of 32; x (R16(rows), ldx) and
  // w (R16(n), ldw) bf16, rows beyond rows / n readable.
  void (*linear_fwd_bf16)(float* y, const uint16_t* x, int ldx, const uint16_t* w, int ldw,
                          int rows, int k, int n);
  // dx (rows, k) = dy (rows, :n) . w (n, k) (overwrites); n a multiple of 32 (dy's columns and
  // wp's pair rows zero beyond the real n); dy (R16(rows), ldy) bf16 (rows beyond readable);
  // wp pairs (n / 2, ldw), ldw >= R16(k), columns beyond k readable:
  // wp[t][i] = (w[2t][i], w[2t + 1][i]).
  void (*linear_bwd_input_bf16)(float* dx, const uint16_t* dy, int ldy, const uint32_t* wp,
                                int ldw, int rows, int k, int n);
  // dw (n, :cols) with row stride ldw += dyt (n, :rows) . x (rows, :cols); rows a multiple of 32
  // (dyt's columns and xp's pair rows zero beyond the real batch); dyt (R16(n), ldt) bf16 = dy
  // transposed (rows beyond n readable); xp pairs (rows / 2, ldx), ldx >= R16(cols), columns
  // beyond cols readable: xp[t][c] = (x[2t][c], x[2t + 1][c]).
  void (*linear_bwd_weight_bf16)(float* dw, int ldw, const uint16_t* dyt, int ldt,
                                 const uint32_t* xp, int ldx, int rows, int n, int cols);
  // acc (cols) += sum over the rows of x (rows, cols), in row order, in fp32 (bias gradients
  // next to the bf16 weight gradient).
  void (*sum_rows)(float* acc, const float* x, size_t rows, int cols);
  // Independent bf16 dot-product chains (VDPBF16PS / TDPBF16PS); returns the flops executed.
  double (*bf16_peak)(int64_t iters);
  // conv3x3_fwd_bf16 with its result rounded to bf16 in the epilogue (the bf16 pipeline: the
  // next layer's operand is written directly), bit for bit to_bf16 of conv3x3_fwd_bf16's out.
  // Optional (null: the drivers round conv3x3_fwd_bf16's fp32 result with to_bf16).
  void (*conv3x3_fwd_bf16_out)(uint16_t* out, const uint16_t* in, const uint32_t* wp,
                               const float* bias, const Conv3x3Dims& d, int rows, bool relu);
  // wino2_fwd / wino4_fwd with bf16 products (the forward and the input gradient; the weight
  // gradient stays direct in bf16): each input tile is transformed in fp32 from fp32 in32 or bf16
  // in16 (exactly one non-null), the transformed tile rounded to bf16, the alpha^2 GEMMs run on
  // pairs with fp32 sums, and M is transformed back in fp32 into fp32 out32 or, rounded to bf16
  // in the epilogue, into out16 (exactly one non-null). up: pairs (A2, CP, COP), CP = (Cin + 1)
  // / 2, COP = R32(Cout): up[xi][t][co] = (bf16 u[xi][2t][co], bf16 u[xi][2t + 1][co]), zero
  // beyond Cin / Cout. scratch: A2 T (CP + COP) floats, T = min(kWinoGroup, tiles of the rows).
  // Optional (null: bf16 convolutions run direct).
  void (*wino2_fwd_bf16)(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                         const uint32_t* up, const float* bias, const Conv3x3Dims& d, int pad,
                         int ty0, int ty1, bool relu, float* scratch);
  void (*wino4_fwd_bf16)(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                         const uint32_t* up, const float* bias, const Conv3x3Dims& d, int pad,
                         int ty0, int ty1, bool relu, float* scratch);
};

// Tile rows of one weight-gradient band (the transformed tiles of a band stay in L2).
inline constexpr int kWinoWgradBand = 3;
// Most tiles the forward kernels transform and multiply at once (one GEMM register block; 12 =
// a whole tile row of conv2-4 in F(4x4); smaller groups, 3-5, measured no faster).
inline constexpr int kWinoGroup = 12;

// Filled by each ISA's translation unit.
void fill_reference_table(Table& t);
// The scalar reference twins of the Winograd entries (winograd.cpp), called by
// fill_reference_table.
void fill_winograd_reference(Table& t);
void fill_avx2_table(Table& t);
void fill_avx512_table(Table& t);
void fill_avx512bf16_table(Table& t);
// The bf16 Winograd entries (winograd_avx512bf16.cpp), called by fill_avx512bf16_table.
void fill_winograd_avx512bf16(Table& t);
// The avx512bf16 table with its bf16 products (convolutions, Linear, peak) on AMX tiles.
void fill_amx_table(Table& t);

}  // namespace hands::kernels
