// The DAgger policy of the cube-grasping study (issue 16; ../shared/docs/CUBE.md §6):
// torchvision's ResNet-18 without its fc (conv 7x7/2 + BN + ReLU, max-pool 3x3/2, four stages
// of two BasicBlocks, 64-128-256-512 channels, stages 2-4 downsampling by a 3x3/2 conv with a
// 1x1/2 conv + BN shortcut, adaptive average pool) -> Linear(512 -> 64) -> concatenated after
// the proprioception -> MLP of Tanh layers (the paper's 32-32 by default; the authors' code has
// 64-64) -> Linear -> the mean of a diagonal Gaussian whose log-std is a learned,
// state-independent vector (SB3's ActorCriticPolicy; its value head is never trained by DAgger
// and is left out).
//
// Input: uint8 images (B, H, W, 3) channels-last, read as x / 255 (SB3's preprocessing, no
// ImageNet normalisation), and proprio (B, P). Every activation is channels-last; the
// parameters live in one ParamStore (Adam over all of them), BatchNorm's running statistics in
// a separate buffer (they are state, not parameters).
//
// Loss (imitation's BC): -mean_b log pi(a_b | o_b) - entropy_coef * entropy, entropy of the
// diagonal Gaussian (the same for every sample).
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "learn/kernels/kernels.hpp"
#include "learn/kernels/resnet_kernels.hpp"
#include "learn/nn/layers.hpp"
#include "learn/nn/params.hpp"

namespace hands::learn {

struct ResNetPolicyConfig {
  int height = 84, width = 84;  // image size
  int base_width = 64;          // stage-1 channels (torchvision: 64; the golden test uses less)
  int feature_dim = 64;         // Linear(8 base_width -> feature_dim) after the pooling
  int proprio_dim = 6;          // contact flags (2), gripper (1), EE position (3)
  std::vector<int> hidden{32, 32};  // Tanh MLP widths (the paper; the authors' code: 64, 64)
  int action_dim = 4;
  double entropy_coef = 1e-3;
  // Of every convolution and Linear product (kernels.hpp); BatchNorm, pooling, the loss, the
  // parameters and Adam stay fp32. bf16 needs a Table with bf16 (forward / backward throw
  // hands::Error naming the table otherwise).
  kernels::Precision precision = kernels::Precision::fp32;
};

// A convolution (no bias) followed by BatchNorm2d.
struct ConvBn {
  kernels::ConvDims dims{};
  size_t w = 0, gamma = 0, beta = 0;  // offsets in the ParamStore
  size_t running = 0;                 // running mean (C) then running var (C) in the state buffer
};

// A BasicBlock: relu(bn2(conv2(relu(bn1(conv1(x))))) + shortcut), shortcut = x or bn(conv 1x1/2 x);
// indices into ResNetPolicy::convbns().
struct ResBlock {
  int c1 = -1, c2 = -1, down = -1;
};

class ResNetPolicy {
 public:
  // One batch's activations and gradients, sized for max_batch.
  struct Acts {
    Acts(const ResNetPolicy& net, int max_batch);
    int max_batch, batch = 0;
    bool train = true;
    const uint8_t* obs = nullptr;
    const float* proprio = nullptr;
    // Per ConvBn (network order, convbns()): conv output t, BN output y, batch mean and rstd.
    std::vector<std::vector<float>> t, y, mean, rstd;
    std::vector<float> pool;               // max-pool output (B, H/4, W/4, C)
    std::vector<int32_t> pool_arg;
    std::vector<float> avg, feat, cat;     // (B, 8 C), (B, F), (B, P + F)
    std::vector<std::vector<float>> h;     // MLP hidden outputs (after Tanh)
    std::vector<float> mu;                 // (B, A)
    std::vector<float> g0, g1, g2, g3;     // activation-gradient scratch (largest map)
    std::vector<float> gh0, gh1;           // MLP gradient scratch
    kernels::ResConvWorkspace ws;
  };
  struct Loss {
    double loss = 0, nll = 0, entropy = 0;
  };

  explicit ResNetPolicy(const ResNetPolicyConfig& cfg);
  // SB3's ortho_init: orthogonal weights with gain sqrt(2) for every convolution and Linear of
  // the feature extractor and the MLP, 0.01 for the action head, zero biases; BatchNorm weight
  // 1, bias 0, running mean 0, running var 1; log-std 0. Tensor i draws from (seed, stream i).
  void init(uint64_t seed);

  // mean (B, A) of the Gaussian. train: BatchNorm on batch statistics, running statistics
  // updated; else on the running statistics. obs (B, H, W, 3), proprio (B, P) must stay valid
  // until backward.
  const float* forward(Acts& a, const uint8_t* obs, const float* proprio, int batch, bool train,
                       const kernels::Table& k = kernels::table());
  // The loss of the last forward against expert actions (B, A) (no gradients).
  Loss loss(const Acts& a, const float* actions) const;
  // The loss and its gradient, accumulated (+=) into params().grad.
  Loss backward(Acts& a, const float* actions, const kernels::Table& k = kernels::table());

  ParamStore& params() { return ps_; }
  const ParamStore& params() const { return ps_; }
  std::vector<float>& running() { return running_; }
  const std::vector<float>& running() const { return running_; }
  const ResNetPolicyConfig& config() const { return cfg_; }
  // Stem, then per block c1, c2 and the shortcut's conv if any.
  const std::vector<ConvBn>& convbns() const { return cbs_; }
  const std::vector<ResBlock>& blocks() const { return blocks_; }
  size_t log_std() const { return log_std_; }

  // Every tensor under PyTorch's name (torchvision's resnet18 names under "resnet.", then
  // "img_linear", "mlp.<2 i>" (Sequential with Tanh between), "action_net", "log_std") with
  // its PyTorch shape; running statistics have running = true (offsets into running()).
  struct Tensor {
    std::string name;
    size_t off;
    std::vector<int64_t> shape;
    enum Kind { conv, plain } kind;
    bool running;
  };
  std::vector<Tensor> tensors() const;
  // Tensor values in PyTorch's layout (conv (Cout, Cin, K, K)); grad: the gradient instead.
  std::vector<float> to_torch(const Tensor& t, bool grad = false) const;
  void from_torch(const Tensor& t, const float* v);

  // Multiply-adds of one sample's forward through the convolutions (the FLOP count of the
  // benchmark: forward 2 MACs, backward 4 MACs per sample except conv1's input gradient).
  double conv_macs() const;
  double conv1_macs() const;

 private:
  int add_convbn(int ih, int iw, int cin, int cout, int k, int stride, int pad);
  void convbn_forward(Acts& a, int idx, const float* x, const uint8_t* x8, const float* res,
                      bool relu, const kernels::Table& k);
  // dy w.r.t. the ConvBn's output: dx (input gradient, may be null: skipped), dres (may be
  // null); scratch dt holds the conv output's gradient.
  void convbn_backward(Acts& a, int idx, const float* dy, float* dx, float* dres, float* dt,
                       const float* x, const uint8_t* x8, bool relu, const kernels::Table& k);

  ResNetPolicyConfig cfg_;
  ParamStore ps_;
  std::vector<float> running_;
  size_t running_size_ = 0;
  std::vector<ConvBn> cbs_;  // cbs_[0] is the stem
  std::vector<ResBlock> blocks_;
  Linear img_;
  std::vector<Linear> mlp_;
  Linear head_;
  size_t log_std_ = 0;
  int pool_h_ = 0, pool_w_ = 0, final_c_ = 0, final_hw_ = 0;
};

}  // namespace hands::learn
