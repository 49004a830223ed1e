// The learner's kernels: float32 tensors, channels-last images (B, H, W, C), outputs first.
//
// Every kernel has an always-compiled scalar reference; the convolutions, Adam and the Linear
// products also have AVX2+FMA and AVX-512 variants picked once per process from CPUID
// (HANDS_KERNELS=reference|avx2|avx512|avx512bf16|amx forces one). Threads (oneTBB) split the
// batch; weight gradients sum per-chunk partials over a fixed chunking in a fixed order, so
// results are bit-identical for any thread count.
//
// Precision: the convolutions and Linear products take a Precision (default fp32). bf16 rounds
// both operands of every product to bfloat16 (round to nearest even) and sums in fp32; inputs,
// outputs, biases and bias gradients stay fp32. It needs a table with bf16 entries (avx512bf16:
// VDPBF16PS, amx: TDPBF16PS); calling with Precision::bf16 on another table throws hands::Error.
// The avx512bf16 table's fp32 entries are the avx512 ones, so picking it changes no fp32 result.
//
// Gradient convention: parameter gradients accumulate (+=) into buffers the caller zeroes;
// activation (input) gradients are written (=).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {

// ---- dispatch -------------------------------------------------------------------------------

const char* isa_name(Isa isa);
// Whether this CPU (and OS) can run `isa`. For amx: CPUID reports AMX-TILE and AMX-BF16, Linux
// granted the tile data state (arch_prctl ARCH_REQ_XCOMP_PERM, requested once) and the AMX
// kernels passed a self-check against the avx512bf16 ones on fixed inputs; if the CPU has AMX
// but a step fails, one line on stderr says why.
bool isa_supported(Isa isa);
// The best ISA this CPU supports: amx > avx512bf16 > avx512 > avx2 > reference.
Isa best_isa();
// Parses "reference" | "avx2" | "avx512" | "avx512bf16" | "amx"; throws hands::Error naming the
// value otherwise.
Isa parse_isa(const char* name);
// The table for `isa`; throws hands::Error if the CPU lacks it.
const Table& table_for(Isa isa);
// The process table: HANDS_KERNELS if set (throws if unknown or unsupported), else best_isa().
// Filled once per process.
const Table& table();

// ---- precision ------------------------------------------------------------------------------

enum class Precision { fp32, bf16 };
const char* precision_name(Precision p);
// Parses "fp32" | "bf16"; throws hands::Error naming the value otherwise.
Precision parse_precision(const char* name);
// Whether table `k` has every bf16 entry (the convolutions and Linear products can run in bf16).
bool bf16_supported(const Table& k);

// ---- convolution ----------------------------------------------------------------------------

// Fills oh/ow; throws hands::Error for shapes a 3x3 valid convolution cannot take.
Conv3x3Dims make_conv3x3_dims(int ih, int iw, int cin, int cout, int stride);

// Fixed chunk of the batch that owns one weight-gradient partial (independent of threads).
inline constexpr int kWgradChunk = 4;
// The same for the Winograd weight gradient (its partials are alpha^2 / 9 = 4x larger, so 4x
// fewer of them keep the workspace and the reduction the same size).
inline constexpr int kWinoWgradChunk = 16;

// Which algorithm computes the stride-1 convolutions (convs 2-4 of the encoder):
//   direct     the 3x3 microkernels;
//   winograd2  Winograd F(2x2, 3x3): 16 products per 4 outputs instead of 36;
//   winograd4  Winograd F(4x4, 3x3): 36 products per 16 outputs instead of 144 (the fp32
//              default: the fp32 update 1.2-1.4x faster, learning test passed; README, Winograd).
// "winograd" names winograd4. Stride-2 layers and the uint8 first layer always run direct; in
// bf16 the weight gradient does too (Winograd there: forward and input gradient, with bf16
// products in the transformed domain). Error bounds: winograd.hpp / README / test_winograd.cpp.
enum class ConvAlgo { direct, winograd2, winograd4 };
const char* conv_algo_name(ConvAlgo a);
// Parses "direct" | "winograd" | "winograd2" | "winograd4"; throws hands::Error naming `what`
// and the value.
ConvAlgo parse_conv_algo(const char* name, const char* what = "HANDS_CONV");
// The process default for precision p: set_conv_algo's last value, else the environment (read
// once; an unknown value throws hands::Error): fp32 HANDS_CONV, default winograd4; bf16
// HANDS_CONV_BF16, default direct. The encoder layers read it at every call.
ConvAlgo conv_algo(Precision p = Precision::fp32);
// Overrides the process default of precision p (benchmarks and tests compare algorithms in one
// process; do not call while another thread runs the learner).
void set_conv_algo(ConvAlgo a, Precision p = Precision::fp32);
// Which product of a convolution a FLOP count is for.
enum class ConvOp { forward, backward_input, backward_weight };
// Whether `a` changes how op of the convolution (d, p) is computed (Winograd: stride 1; in bf16
// not the weight gradient).
bool uses_winograd(ConvAlgo a, const Conv3x3Dims& d, Precision p,
                   ConvOp op = ConvOp::forward);

// FLOPs one call executes (a multiply-add counts 2). Direct: 2 * 9 * Cin * Cout * OH * OW per
// image for every op (the count "% of the FMA bound" has always used). Winograd (where
// uses_winograd(a, d, p, op)): the alpha^2 GEMMs over the (ragged) tiles plus the input / output
// (forward, input gradient) or input / dout (weight gradient) transforms, each counted as 2 per
// nonzero of the transform matrices; the once-per-call weight transforms are left out.
double conv3x3_flops(const Conv3x3Dims& d, int batch, ConvOp op, ConvAlgo a, Precision p);

// Scratch a convolution's backward needs, sized once for a maximum batch.
class ConvWorkspace {
 public:
  ConvWorkspace() = default;
  ConvWorkspace(const Conv3x3Dims& d, int max_batch);
  float* wt() { return wt_.data(); }            // (3, 3, Cout, Cin) flipped, transposed weights
  // (chunks, 9 * Cin * Cout + Cout); stride 1 also fits the Winograd partials
  // (wino chunks, 36 * Cin * Cout + Cout).
  float* partials() { return partials_.data(); }
  int max_batch() const { return max_batch_; }

 private:
  std::vector<float> wt_, partials_;
  int max_batch_ = 0;
};

// The trailing ConvAlgo of conv3x3_forward / _backward_input / _backward_weight picks direct or
// Winograd where uses_winograd(a, d, p) holds; results match direct within the Winograd bound.
//
// out (B, OH, OW, Cout) = [relu](conv(in (B, IH, IW, Cin), w (3, 3, Cin, Cout)) + bias (Cout)).
void conv3x3_forward(float* out, const float* in, const float* w, const float* bias,
                     const Conv3x3Dims& d, int batch, bool relu, const Table& k = table(),
                     Precision p = Precision::fp32, ConvAlgo a = ConvAlgo::direct);
// The same on uint8 pixels in (B, IH, IW, Cin), applying x / 255 - 0.5 on the fly.
void conv3x3_forward_u8(float* out, const uint8_t* in, const float* w, const float* bias,
                        const Conv3x3Dims& d, int batch, bool relu, const Table& k = table(),
                        Precision p = Precision::fp32);
// din (B, IH, IW, Cin) = gradient w.r.t. the input given dout (B, OH, OW, Cout) (overwrites).
void conv3x3_backward_input(float* din, const float* dout, const float* w, const Conv3x3Dims& d,
                            int batch, ConvWorkspace& ws, const Table& k = table(),
                            Precision p = Precision::fp32, ConvAlgo a = ConvAlgo::direct);
// dw (3, 3, Cin, Cout) += ..., db (Cout) += ... from in (B, IH, IW, Cin), dout (B, OH, OW, Cout).
// In bf16, db is still summed in fp32 from the fp32 dout.
void conv3x3_backward_weight(float* dw, float* db, const float* in, const float* dout,
                             const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                             const Table& k = table(), Precision p = Precision::fp32,
                             ConvAlgo a = ConvAlgo::direct);
// The same with uint8 input (B, IH, IW, Cin) read as x / 255 - 0.5.
void conv3x3_backward_weight_u8(float* dw, float* db, const uint8_t* in, const float* dout,
                                const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                const Table& k = table(), Precision p = Precision::fp32);

// The input gradient and the ReLU backward of the layer below in one pass: din = (the input
// gradient of dout) * (y > 0), y (B, IH, IW, Cin) that layer's ReLU output, given as fp32 (y) or
// as bf16 (y16, the bf16 pipeline's activation): exactly one is non-null. Each task masks the
// rows it has just written while they are in cache, instead of a second pass over din. Bit for
// bit conv3x3_backward_input then relu_backward (or relu_backward_bf16).
void conv3x3_backward_input_relu(float* din, const float* dout, const float* w, const float* y,
                                 const uint16_t* y16, const Conv3x3Dims& d, int batch,
                                 ConvWorkspace& ws, const Table& k = table(),
                                 Precision p = Precision::fp32, ConvAlgo a = ConvAlgo::direct);
// Whether the encoder uses conv3x3_backward_input_relu (else the two calls): the last
// set_fused_relu_backward, else HANDS_FUSED_RELU (0 | 1, read once), else off: the interleaved
// measurement (bench_update BM_UpdateFusedRelu) found it no faster, so it stays an option.
bool fused_relu_backward();
void set_fused_relu_backward(bool on);

// ---- the bf16 pipeline: activations stay bf16 between convolutions -------------------------
//
// In bf16 every product rounds its operands to bf16 anyway, so a layer whose output only feeds
// bf16 products can write that output as bf16 directly (the epilogue rounds the fp32 result, as
// to_bf16 would) and the next layer reads it without a conversion pass. Results are bit for bit
// those of the fp32-in / fp32-out bf16 entry points above on the same values.
//
// Whether the encoder runs its bf16 convolutions this way: set_bf16_pipeline's last value, else
// HANDS_BF16_PIPELINE (0 | 1, read once; another value throws hands::Error), else on. (The
// switch exists so bench_update can measure the old path against the new in one process.)
bool bf16_pipeline();
void set_bf16_pipeline(bool on);
// bf16 elements a bf16-input convolution may read past the end of its input rows: a buffer
// handed to the *_from_bf16 functions has at least this many readable (finite) bf16 after its
// last image.
size_t conv3x3_bf16_slack(const Conv3x3Dims& d);
// out (B, OH, OW, Cout) bf16 = bf16([relu](conv + bias)) from uint8 pixels (as
// conv3x3_forward_u8 in bf16).
void conv3x3_forward_u8_to_bf16(uint16_t* out, const uint8_t* in, const float* w,
                                const float* bias, const Conv3x3Dims& d, int batch, bool relu,
                                const Table& k = table());
// The same from a bf16 input (B, IH, IW, Cin) (+ slack): to bf16 (out16) or to fp32 (out).
// `a`: Winograd where uses_winograd(a, d, bf16) (the input transform reads the bf16 in place).
void conv3x3_forward_bf16_to_bf16(uint16_t* out, const uint16_t* in, const float* w,
                                  const float* bias, const Conv3x3Dims& d, int batch, bool relu,
                                  const Table& k = table(), ConvAlgo a = ConvAlgo::direct);
void conv3x3_forward_from_bf16(float* out, const uint16_t* in, const float* w, const float* bias,
                               const Conv3x3Dims& d, int batch, bool relu,
                               const Table& k = table(), ConvAlgo a = ConvAlgo::direct);
// conv3x3_backward_weight in bf16 with the input already bf16 (B, IH, IW, Cin) (+ slack).
void conv3x3_backward_weight_from_bf16(float* dw, float* db, const uint16_t* in,
                                       const float* dout, const Conv3x3Dims& d, int batch,
                                       ConvWorkspace& ws, const Table& k = table());
// dx (n) = dy * (y > 0) for a bf16 ReLU output y (the bf16 pipeline's saved activation). dx may
// alias dy.
void relu_backward_bf16(float* dx, const float* dy, const uint16_t* y, size_t n);

// ---- linear (rows = batch) ------------------------------------------------------------------

// y (B, N) = x (B, K) . w (N, K)^T + b (N)   (b may be null).
void linear_forward(float* y, const float* x, const float* w, const float* b, int batch, int k,
                    int n, const Table& kt = table(), Precision p = Precision::fp32);
// dx (B, K) = dy . w (dx may be null: skipped); dw (N, K) += dy^T . x; db (N) += sum_b dy
// (db in fp32 in either precision).
void linear_backward(float* dx, float* dw, float* db, const float* dy, const float* x,
                     const float* w, int batch, int k, int n, const Table& kt = table(),
                     Precision p = Precision::fp32);

// ---- elementwise, normalisation, losses -----------------------------------------------------

// y (n) = max(x, 0). y may alias x.
void relu_forward(float* y, const float* x, size_t n);
// dx (n) = dy * (y > 0), y the ReLU output. dx may alias dy.
void relu_backward(float* dx, const float* dy, const float* y, size_t n);
// y (n) = tanh(x). y may alias x.
void tanh_forward(float* y, const float* x, size_t n);
// dx (n) = dy * (1 - y^2), y the tanh output. dx may alias dy.
void tanh_backward(float* dx, const float* dy, const float* y, size_t n);

inline constexpr float kLayerNormEps = 1e-5f;  // PyTorch's default
// Per row of x (B, N): y = (x - mean) * rstd * gamma (N) + beta (N); saves mean (B), rstd (B).
void layernorm_forward(float* y, float* mean, float* rstd, const float* x, const float* gamma,
                       const float* beta, int batch, int n);
// dx (B, N) = input gradient (overwrites); dgamma (N) +=, dbeta (N) +=.
void layernorm_backward(float* dx, float* dgamma, float* dbeta, const float* dy, const float* x,
                        const float* mean, const float* rstd, const float* gamma, int batch,
                        int n);

// One input of a row-wise concatenation: rows of `cols` floats with row stride `cols`.
struct ConcatPart {
  const float* data;  // (B, cols)
  int cols;
};
// out (B, sum cols) = [part0 | part1 | ...] per row.
void concat_rows(float* out, const ConcatPart* parts, int nparts, int batch);
// The backward of concat_rows: part i's gradient (B, cols_i) = columns of dout (B, sum cols).
struct ConcatGrad {
  float* data;  // (B, cols) or null to skip
  int cols;
};
void concat_rows_backward(const ConcatGrad* parts, int nparts, const float* dout, int batch);

// Mean squared error over n values: returns mean((pred - target)^2); dpred (n) += scale * the
// loss's gradient (2 (pred - target) / n) if dpred is not null.
double mse_loss(float* dpred, const float* pred, const float* target, size_t n,
                float scale = 1.0f);
// The l2 ablation's loss between row-normalised features, as the authors' F.normalize +
// F.mse_loss: with u = pred_r / max(|pred_r|, eps) and v = target_r / max(|target_r|, eps) per
// row r of (rows, cols), returns mean over rows * cols of (u - v)^2; dpred (rows, cols) += scale
// * its gradient with respect to pred through the normalisation (the target is a constant: stop
// gradient), if dpred is not null. Below eps the norm is the constant eps, as clamp_min.
inline constexpr float kNormalizeEps = 1e-12f;  // F.normalize's default
double normalized_mse_loss(float* dpred, const float* pred, const float* target, int rows,
                           int cols, float scale = 1.0f);
// out (n) = min(a, b).
void min_forward(float* out, const float* a, const float* b, size_t n);
// da (n) += dout where a <= b, db (n) += dout elsewhere (ties go to a, as torch.min does not
// define; either is a valid subgradient).
void min_backward(float* da, float* db, const float* dout, const float* a, const float* b,
                  size_t n);

// ---- optimiser and init ---------------------------------------------------------------------

// Hyperparameters in double, as PyTorch's Python floats: 1 - beta is formed before rounding.
struct AdamConfig {
  double lr = 1e-4, beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
};
// One Adam step (PyTorch semantics, bias-corrected, no weight decay) over flat p, m, v, g (n);
// `step` counts from 1. Split over fixed chunks; the result does not depend on threads.
void adam_step(float* p, float* m, float* v, const float* g, size_t n, const AdamConfig& cfg,
               int64_t step, const Table& k = table());

// w (rows, cols) row-major = gain * a random orthogonal matrix (torch.nn.init.orthogonal_:
// QR of a Gaussian matrix, signs fixed by diag(R)); rows < cols gives orthonormal rows.
void orthogonal_init(float* w, int rows, int cols, float gain, uint64_t seed, uint64_t stream);

// ---- augmentation ---------------------------------------------------------------------------

// DrQ-v2 random shift fused with the replay gather and the layout change. For sample b and
// stacked frame f (0 <= f < F), frames[b * F + f] points at a (3, H, W) uint8 frame; shifts
// (B, 2) holds (dx, dy) in [0, 2 * pad]. out (B, H, W, 3 F) uint8 gets
//   out[b, y, x, 3 f + c] = frame[c, clamp(y + dy - pad), clamp(x + dx - pad)],
// i.e. replicate-pad by `pad` then crop H x W at offset (dy, dx).
void random_shift_u8(uint8_t* out, const uint8_t* const* frames, const int* shifts, int batch,
                     int frames_per_sample, int h, int w, int pad = 4);
// shifts (B, 2) uniform integers in [0, 2 * pad]; sample b's pair depends only on
// (seed, stream, counter + b).
void draw_shifts(int* shifts, int batch, int pad, uint64_t seed, uint64_t stream,
                 uint64_t counter);

// ---- sampling -------------------------------------------------------------------------------

// out (n) standard normal; values 2j and 2j+1 come from the Philox block at counter + j of
// (seed, stream), so element i depends only on (seed, stream, counter, i), never on threads.
void normal_fill(float* out, size_t n, uint64_t seed, uint64_t stream, uint64_t counter);
// DrQ-v2's truncated-normal policy sample: a (n) = clamp(mu + clamp(sigma eps, -clip, clip),
// -1 + 1e-6, 1 - 1e-6) with eps from normal_fill; clip <= 0 means no noise clipping (acting).
// The backward is straight-through: d mu = d a (the clamps pass the gradient unchanged).
void policy_sample(float* a, const float* mu, float sigma, float clip, size_t n, uint64_t seed,
                   uint64_t stream, uint64_t counter);

}  // namespace hands::kernels
