// DrQ-v2 with the paper's variational information bottleneck and ablations, built from a spec:
// which cameras feed separate encoders (each with its own trunk and Adam), whether
// proprioception joins the representation, where a VIB sits and whether the l2(z_3 -> z_h)
// loss applies. The paper's seven agents (and `p`) are presets of this one agent.
//
//   update():  sample -> augment -> encode -> critic + encoder step -> actor step -> soft update
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "learn/nn/layers.hpp"
#include "learn/nn/params.hpp"
#include "learn/replay/replay.hpp"

namespace hands::learn {

struct AgentSpec {
  std::string name;                  // preset name, e.g. "h+3+p+vib3"
  std::vector<std::string> cameras;  // one encoder per camera, in replay/obs camera order
  bool proprio = true;               // concatenate the stacked proprioception
  std::vector<float> vib_beta;       // per camera: < 0 no VIB, else KL weight beta
  // l2: (alpha / B) mean((z^[from] - stopgrad z^[to])^2), z^ = z / |z| per row (the authors')
  int l2_from = -1, l2_to = -1;
  float l2_alpha = 0;
};

// Per-task regularisation weights of the paper (FACTS.md section 5).
struct TaskRegularisers {
  float beta3 = 10, beta_h = 0.001f, beta3_alt = 1, alpha3 = 1e8f;
};
TaskRegularisers task_regularisers(const std::string& task);

// The paper's agents: h+p, 3+p, h+3+p, h+3+p+vib3, h+3+p+vibh+vib3, 3'+3+p+vib3, h+3+p+l2, p.
AgentSpec agent_preset(const std::string& name, const TaskRegularisers& reg);
std::vector<std::string> agent_preset_names();

struct AgentConfig {
  AgentSpec spec;
  int height = 84, width = 84, frame_stack = 3;
  int proprio_dim = 4, action_dim = 4;
  int feature_dim = 50, hidden = 1024, encoder_layers = 4, filters = 32;
  int batch = 256;
  double lr = 1e-4;
  float tau = 0.01f;
  float std_clip = 0.3f;
  float std_init = 1.0f, std_final = 0.1f;
  int64_t std_steps = 500000;  // agent steps of the linear std schedule
  int max_act_batch = 64;      // most envs act() is called for at once
  uint64_t seed = 1;
  // Of every encoder, trunk, actor and critic (and target critic) product: bf16 operands with
  // fp32 accumulation needs a kernel table with bf16 (kernels::bf16_supported); parameters,
  // Adam, LayerNorm, Tanh, the losses and the VIB terms are fp32 either way.
  kernels::Precision precision = kernels::Precision::fp32;
};

struct UpdateMetrics {
  double critic_loss = 0, actor_loss = 0, q_mean = 0, target_mean = 0;
  double kl = 0, kl_weighted = 0;  // sum over VIB cameras of KL and of beta * KL
  double l2 = 0;                   // mean squared z^_from - z^_to of the normalised rows
  double l2_weighted = 0;          // (alpha / B) * l2, the term in the critic objective
};

class Agent {
 public:
  explicit Agent(const AgentConfig& config);
  ~Agent();
  Agent(const Agent&) = delete;
  Agent& operator=(const Agent&) = delete;

  // The exploration std at agent step `step`: linear from std_init to std_final.
  float stddev(int64_t step) const;

  // Actions (n, A) for n envs. frames[(e * C + c) * F + f] points at env e's camera c frame f
  // (3, H, W) uint8 (f = 0 oldest); proprio (n, F * P) the stacked proprioception. `eval` acts
  // with the mean; otherwise mean + N(0, std^2) clipped to [-1, 1], noise drawn from `counter`.
  void act(float* actions, const uint8_t* const* frames, const float* proprio, int n,
           int64_t step, bool eval, uint64_t counter);

  // One update from `replay` with `batch` transitions drawn by `rng`; `step` is the agent step
  // (for the std schedule) and `update_index` names this update's random streams.
  UpdateMetrics update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index);

  const AgentConfig& config() const { return config_; }
  int num_cameras() const { return static_cast<int>(config_.spec.cameras.size()); }
  int repr_dim() const { return repr_dim_; }
  // Every parameter store, in a fixed order (encoders, actor, critic, critic target), for
  // checkpoints and export.
  std::vector<ParamStore*> stores();
  std::vector<std::string> store_names() const;
  // FLOPs of one update (multiply-adds count 2), for the benchmark's peak bound, with every
  // convolution counted as a direct one (so "% of bound" compares across algorithms).
  double update_flops() const;
  // The FLOPs one update executes with the convolution algorithm `a` (kernels::conv3x3_flops:
  // Winograd GEMMs + transforms for the layers it runs); equals update_flops() for direct.
  double update_flops_executed(kernels::ConvAlgo a) const;

  // The update's stages, public so tests and benchmarks can drive them one at a time.
  struct Batch;
  void gather(const Replay& replay, Rng& rng, int64_t update_index);
  UpdateMetrics update_from_batch(int64_t step, int64_t update_index);
  // The critic's target y for the gathered batch (no gradient), then the whole critic objective
  // (MSE of both heads + beta KL + alpha l2) and its gradients in the critic's and encoders'
  // stores, without an optimiser step: what the gradient check differentiates.
  void critic_target(int64_t step, int64_t update_index, UpdateMetrics& m);
  double critic_loss_backward(int64_t update_index, UpdateMetrics& m);
  // The actor objective -mean min(Q1, Q2)(z, a(mu)) on the batch's representation and its
  // gradient in the actor's store (no optimiser step).
  double actor_loss_backward(int64_t step, int64_t update_index, UpdateMetrics& m);
  Batch& batch() { return *batch_; }

  // For export / import (tools/interchange): the layers (offsets into stores()), the gathered
  // batch's inputs (writable, to replay an exported batch) and each draw's random stream
  // (Philox with the config's seed): (purpose, camera, update or act counter).
  const Encoder& encoder(int cam) const;
  const Trunk& trunk(int cam) const;
  const Mlp& actor() const { return *actor_; }
  const Mlp& q(int head, bool target) const { return *(target ? (head ? q2_t_ : q1_t_) : (head ? q2_ : q1_)); }
  struct BatchInputs {
    std::vector<uint8_t*> obs, next;  // per camera: (B, H, W, 3 F) augmented stacks
    float *p_obs, *p_next;            // (B, F * P)
    float *action, *reward;           // (B, A), (B)
    float* discount;                  // (B) bootstrap discount (g^nstep, 0 at a terminal)
  };
  BatchInputs batch_inputs();
  enum Purpose : uint64_t {
    kAugObs = 1, kAugNext, kVibObs, kVibNext, kTargetNoise, kActorNoise, kActNoise, kActVib, kInit
  };
  static uint64_t stream(Purpose p, int cam, int64_t index);
  // Initial weights: every layer draws from its own stream, init_stream(module, layer) =
  // stream(kInit, module, layer), so no two layers share Gaussian draws (as PyTorch's one
  // sequential generator gives independent layers). Module c < kActorModule is camera c's
  // encoder: layer i < encoder_layers its conv i, kTrunkLayer its trunk; kActorModule,
  // kQ1Module and kQ2Module are the actor and the two Q heads, layers 0..2 their Linears.
  // (Encoder::init and Mlp::init take their first layer's stream and add the layer index.)
  static constexpr int kActorModule = 0x80, kQ1Module = 0x81, kQ2Module = 0x82;
  static constexpr int64_t kTrunkLayer = 0x10000;
  static uint64_t init_stream(int module, int64_t layer) { return stream(kInit, module, layer); }

 private:
  struct Camera;
  void encode(Camera& cam, const uint8_t* obs, int n, bool train_acts, uint64_t noise_stream,
              float* z);
  void encode_backward(Camera& cam, const float* dz, int n, UpdateMetrics& m);
  void critic_forward(const float* x, int n, float* q1, float* q2, bool target);
  void update_critic(int64_t step, int64_t update_index, UpdateMetrics& m);
  void update_actor(int64_t step, int64_t update_index, UpdateMetrics& m);

  AgentConfig config_;
  int repr_dim_ = 0;
  std::vector<std::unique_ptr<Camera>> cams_;
  ParamStore actor_ps_, critic_ps_, target_ps_;
  std::unique_ptr<Mlp> actor_, q1_, q2_, q1_t_, q2_t_;
  std::unique_ptr<Batch> batch_;
  struct ActState;
  std::unique_ptr<ActState> act_;
};

}  // namespace hands::learn
