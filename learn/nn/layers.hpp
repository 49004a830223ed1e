// DrQ-v2's layers composed from the kernels, each with an explicit forward and backward over
// preallocated activations. A layer object holds dimensions and offsets into a ParamStore (it
// is built before the store is finalised and initialised after); an Acts object holds one
// batch's activations and activation gradients, so the same layer can run on several batches
// (obs and next_obs) without reallocating.
//
// Backward accumulates parameter gradients (+=) into the store's gradient buffer.
//
// Precision: each layer runs its convolutions / Linear products in fp32 (default) or bf16 (bf16
// operands, fp32 accumulation: kernels.hpp). Parameters, gradients, Adam, biases, LayerNorm,
// Tanh and ReLU stay fp32 either way.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "learn/kernels/kernels.hpp"
#include "learn/nn/params.hpp"

namespace hands::learn {

// ---- building blocks ------------------------------------------------------------------------

// 3x3 valid convolution followed by ReLU. Weight (3, 3, Cin, Cout), bias (Cout).
struct ConvRelu {
  kernels::Conv3x3Dims dims{};
  size_t w = 0, b = 0;  // offsets in the store
  ConvRelu() = default;
  ConvRelu(ParamStore& ps, const kernels::Conv3x3Dims& d);
  // Orthogonal weight (PyTorch's (Cout, Cin * 9) flattening) with `gain`, zero bias.
  void init(ParamStore& ps, float gain, uint64_t seed, uint64_t stream) const;
};

// y = x w^T + b. Weight (out, in) as PyTorch, bias (out).
struct Linear {
  int in = 0, out = 0;
  size_t w = 0, b = 0;
  kernels::Precision precision = kernels::Precision::fp32;  // of both products
  const char* profile_name = "linear";  // its section in kernels/profile.hpp's breakdown
  Linear() = default;
  Linear(ParamStore& ps, int in_dim, int out_dim,
         kernels::Precision p = kernels::Precision::fp32);
  void init(ParamStore& ps, float gain, uint64_t seed, uint64_t stream) const;
  // y (B, out) from x (B, in).
  void forward(const ParamStore& ps, float* y, const float* x, int batch,
               const kernels::Table& k = kernels::table()) const;
  // dx (B, in) written (may be null); weight / bias gradients accumulated.
  void backward(ParamStore& ps, float* dx, const float* dy, const float* x, int batch,
                const kernels::Table& k = kernels::table()) const;
};

// ---- encoder --------------------------------------------------------------------------------

// uint8 (B, H, W, C) -> x / 255 - 0.5 -> conv C->F stride 2 -> ReLU -> (layers - 1) x (conv F->F
// stride 1 -> ReLU). With 84 x 84 x 9 and 4 layers: 84 -> 41 -> 39 -> 37 -> 35, out 39200
// values per sample, flattened channels-last (y, x, f) (PyTorch flattens (f, y, x): a fixed
// permutation of the trunk's input columns, so the function class and init are the same).
class Encoder {
 public:
  struct Config {
    int height = 84, width = 84, channels = 9, filters = 32, layers = 4;
    kernels::Precision precision = kernels::Precision::fp32;  // of every convolution
  };
  struct Acts {
    // with_grad = false: forward only (acting, next_obs targets), no gradient buffers.
    Acts(const Encoder& enc, int max_batch, bool with_grad = true);
    int max_batch, batch = 0;
    bool with_grad;
    const uint8_t* obs = nullptr;            // (B, H, W, C), the last forward's input
    std::vector<std::vector<float>> a;       // per layer: output (B, OH, OW, F)
    // The bf16 pipeline (precision bf16 and kernels::bf16_pipeline()): layer i < last writes its
    // output here as bf16 (+ the next layer's read slack), and a[i] is then not written; the
    // last layer still writes a.back() in fp32 (the trunk's input). Sized on first use.
    std::vector<std::vector<uint16_t>> a16;
    bool piped = false;                      // whether the last forward used a16
    std::vector<std::vector<float>> g;       // 2 ping-pong gradient buffers (largest layer)
    std::vector<kernels::ConvWorkspace> ws;  // per layer (with_grad only)
  };

  Encoder(ParamStore& ps, const Config& cfg);
  // Gain sqrt(2), zero bias; conv i draws from stream + i (callers space their streams).
  void init(ParamStore& ps, uint64_t seed, uint64_t stream) const;
  int out_dim() const;
  const std::vector<ConvRelu>& convs() const { return convs_; }
  const Config& config() const { return cfg_; }
  kernels::Precision precision() const { return cfg_.precision; }
  void set_precision(kernels::Precision p) { cfg_.precision = p; }

  // Returns acts.a.back().data(): (B, out_dim).
  const float* forward(const ParamStore& ps, Acts& acts, const uint8_t* obs, int batch,
                       const kernels::Table& k = kernels::table()) const;
  // d_out (B, out_dim): gradient w.r.t. the last forward's output. Accumulates the convs'
  // parameter gradients (the encoder needs no gradient w.r.t. its pixels).
  void backward(ParamStore& ps, Acts& acts, const float* d_out,
                const kernels::Table& k = kernels::table()) const;

 private:
  Config cfg_;
  std::vector<ConvRelu> convs_;
};

// ---- trunk ----------------------------------------------------------------------------------

// Linear(in -> width) -> LayerNorm(width) -> Tanh. DrQ-v2 uses width 50; the VIB variant uses
// 100 and the agent splits the output into mean / log-std.
class Trunk {
 public:
  struct Acts {
    Acts(const Trunk& t, int max_batch);
    int max_batch, batch = 0;
    const float* x = nullptr;             // (B, in), the last forward's input
    std::vector<float> h, mean, rstd, z;  // (B, width), (B), (B), (B, width)
    std::vector<float> dh, dn;            // (B, width) scratch gradients
  };

  // `p`: the precision of the Linear (LayerNorm and Tanh are fp32).
  Trunk(ParamStore& ps, int in_dim, int width, kernels::Precision p = kernels::Precision::fp32);
  void init(ParamStore& ps, uint64_t seed, uint64_t stream) const;  // gain 1, LN gamma 1, beta 0
  int in_dim() const { return fc_.in; }
  int width() const { return fc_.out; }
  const Linear& fc() const { return fc_; }
  size_t gamma() const { return gamma_; }
  size_t beta() const { return beta_; }
  kernels::Precision precision() const { return fc_.precision; }
  void set_precision(kernels::Precision p) { fc_.precision = p; }

  // Returns acts.z.data(): (B, width).
  const float* forward(const ParamStore& ps, Acts& acts, const float* x, int batch,
                       const kernels::Table& k = kernels::table()) const;
  // dz (B, width); dx (B, in) written (may be null).
  void backward(ParamStore& ps, Acts& acts, const float* dz, float* dx,
                const kernels::Table& k = kernels::table()) const;

 private:
  Linear fc_;
  size_t gamma_ = 0, beta_ = 0;
};

// ---- MLP heads --------------------------------------------------------------------------------

// Linear(in -> hidden) -> ReLU -> Linear(hidden -> hidden) -> ReLU -> Linear(hidden -> out).
class Mlp {
 public:
  struct Acts {
    Acts(const Mlp& m, int max_batch);
    int max_batch, batch = 0;
    const float* x = nullptr;      // (B, in)
    std::vector<float> h1, h2, y;  // (B, hidden), (B, hidden), (B, out)
    std::vector<float> d1, d2;     // (B, hidden)
  };

  // `p`: the precision of the three Linear layers (ReLU is fp32).
  Mlp(ParamStore& ps, int in_dim, int hidden, int out_dim,
      kernels::Precision p = kernels::Precision::fp32);
  // Gain 1, zero bias; Linear i (0..2) draws from stream + i (callers space their streams).
  void init(ParamStore& ps, uint64_t seed, uint64_t stream) const;
  int in_dim() const { return l1_.in; }
  int out_dim() const { return l3_.out; }
  const Linear& layer(int i) const { return i == 0 ? l1_ : i == 1 ? l2_ : l3_; }
  kernels::Precision precision() const { return l1_.precision; }
  void set_precision(kernels::Precision p) { l1_.precision = l2_.precision = l3_.precision = p; }

  // Returns acts.y.data(): (B, out).
  const float* forward(const ParamStore& ps, Acts& acts, const float* x, int batch,
                       const kernels::Table& k = kernels::table()) const;
  // dy (B, out); dx (B, in) written (may be null).
  void backward(ParamStore& ps, Acts& acts, const float* dy, float* dx,
                const kernels::Table& k = kernels::table()) const;

 private:
  Linear l1_, l2_, l3_;
};

}  // namespace hands::learn
