// DrQ (Kostrikov, Yarats & Fergus 2020): SAC from pixels with image augmentation, the learner of
// the paper's cube-grasping RL results (Table 1), as the authors' fork moojink/drq runs it
// (CUBE.md section 7) and built from the same kernels, layers and replay as DrQ-v2:
//
//   per camera: conv encoder (4 x 3x3 / 32, strides 2,1,1,1, ReLU) shared by actor and critic,
//     a critic trunk and an actor trunk (Linear -> LayerNorm -> tanh, 50 each), and for the target
//     critic a soft-updated copy of the encoder and the critic trunk;
//   actor: MLP([z_actor | p] -> 1024 -> 1024 -> 2A) -> tanh-squashed Gaussian, log-std in [-10, 2]
//     through tanh (SquashedGaussian);
//   critic: two MLPs([z_critic | p | a] -> 1024 -> 1024 -> 1);
//   temperature alpha = exp(log_alpha), learned, init 0.1, target entropy -A.
//
//   update(): sample -> two random shifts of obs and two of next obs (K = M = 2) ->
//     y = mean over the two next-obs shifts of r + d (min Q'(z', a') - alpha log pi(a' | z')),
//     a' ~ pi(z') (d = gamma^n, or 0 where the next obs ends its episode with timeout_terminal)
//   -> critic + encoder step on the sum over both obs shifts of MSE(Q1, y) + MSE(Q2, y)
//   -> every actor_every updates: actor step on mean(alpha log pi(a|z) - min Q(z, a)), a ~ pi(z),
//      z from the updated encoder on the first obs shift with the conv features detached (the
//      actor's loss trains its own trunk and MLP, never the shared convs), then the temperature
//      step on mean(alpha (-log pi - target_entropy)) with log pi detached
//   -> every target_every updates: soft update (tau) of the target encoder, trunk and Q heads.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "learn/agents/learner.hpp"
#include "learn/nn/layers.hpp"
#include "learn/nn/params.hpp"
#include "learn/nn/squashed_gaussian.hpp"
#include "learn/replay/replay.hpp"

namespace hands::learn {

struct DrqConfig {
  std::string name = "h+p";          // preset name
  std::vector<std::string> cameras;  // one encoder per camera, in replay/obs camera order
  bool proprio = true;               // [z | stacked proprio] for actor and critic
  int height = 84, width = 84, frame_stack = 3;
  int proprio_dim = 4, action_dim = 4;
  int feature_dim = 50, hidden = 1024, encoder_layers = 4, filters = 32;
  int batch = 128;
  double lr = 1e-3;                  // actor, critic (with encoders) and temperature
  float tau = 0.01f;
  float init_temperature = 0.1f;
  float target_entropy = 0;          // 0: -action_dim
  SquashedGaussian policy{};         // log-std bounds [-10, 2]
  int actor_every = 2, target_every = 2;  // in updates
  bool augment = true;               // false: aug=none, every "shift" is the identity
  // Where the next observation is its episode's last (agent step episode_steps), bootstrap with 0
  // (the authors' done_no_max, which stores their timeouts as terminal); false: always gamma^n.
  bool timeout_terminal = false;
  int episode_steps = 0;             // needed with timeout_terminal
  int max_act_batch = 64;
  uint64_t seed = 1;
  kernels::Precision precision = kernels::Precision::fp32;
};

// The cameras of the presets h+p, 3+p, h+3+p and p (no images); throws ArgError("agent", ...) for another name.
DrqConfig drq_preset(const std::string& name);
std::vector<std::string> drq_preset_names();

struct DrqMetrics {
  double critic_loss = 0;  // sum over both obs shifts of MSE(Q1, y) + MSE(Q2, y)
  double q_mean = 0, target_mean = 0;
  double actor_loss = 0, alpha_loss = 0, entropy = 0;  // of the last actor step
  double alpha = 0;                                    // after the update
  bool actor_step = false, target_step = false;
};

class DrqAgent final : public Learner {
 public:
  explicit DrqAgent(const DrqConfig& config);
  ~DrqAgent() override;
  DrqAgent(const DrqAgent&) = delete;
  DrqAgent& operator=(const DrqAgent&) = delete;

  // Learner.
  int num_cameras() const override { return static_cast<int>(config_.cameras.size()); }
  // eval: tanh(mu); otherwise a sample tanh(mu + std eps), eps from `counter`'s stream.
  void act(float* actions, const uint8_t* const* frames, const float* proprio, int n, int64_t step,
           bool eval, uint64_t counter) override;
  LearnerMetrics update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) override;
  float exploration_std(int64_t) const override { return 0.f; }
  // encoder_<cam>..., actor, critic, encoder_<cam>_target..., critic_target, log_alpha.
  std::vector<ParamStore*> stores() override;
  std::vector<std::string> store_names() const override;
  // FLOPs of an average update (the actor step counted 1 / actor_every times).
  double update_flops() const override;

  const DrqConfig& config() const { return config_; }
  int repr_dim() const { return repr_dim_; }
  float alpha() const;
  float target_entropy() const;

  // The update's stages, public so tests and benchmarks can drive them one at a time.
  // gather: samples the batch, augments, and draws every noise of update `update_index`.
  void gather(const Replay& replay, Rng& rng, int64_t update_index);
  DrqMetrics update_from_batch(int64_t update_index);
  // y (no gradient) for the gathered batch.
  void critic_target(DrqMetrics& m);
  // The critic objective and its gradients in the encoders' and critic's stores (zeroed first),
  // no optimiser step; returns the loss.
  double critic_loss_backward(DrqMetrics& m);
  void critic_step();
  // The actor objective at the current parameters and its gradient in the actor's store (zeroed
  // first); keeps log pi of the samples for the temperature. No optimiser step.
  double actor_loss_backward(DrqMetrics& m);
  // The temperature objective mean(alpha (-log pi - target_entropy)) at the last actor
  // objective's samples, its gradient in the log_alpha store (zeroed first).
  double alpha_loss_backward(DrqMetrics& m);
  void actor_alpha_step();
  void soft_update();

  // The gathered batch's inputs (writable, to run a batch made elsewhere, as the golden test does).
  struct BatchInputs {
    std::vector<uint8_t*> obs, next;  // per camera (2B, H, W, 3F): rows [0, B) shift 1, [B, 2B) shift 2
    float *p_obs, *p_next;            // (B, F * P)
    float *action, *reward, *discount;  // (B, A), (B), (B)
    float *eps_target, *eps_actor;    // (2B, A) next-action noise per next-obs row, (B, A)
  };
  BatchInputs batch_inputs();

  // Layers, for tests and the golden interchange. Stores are indexed as stores().
  const Encoder& encoder(int cam) const;
  const Trunk& critic_trunk(int cam) const;
  const Trunk& actor_trunk(int cam) const;
  const Mlp& actor() const { return *actor_; }
  const Mlp& q(int head) const { return head ? *q2_ : *q1_; }

  enum Purpose : uint64_t {
    kAugObs1 = 1, kAugObs2, kAugNext1, kAugNext2, kTargetNoise, kActorNoise, kActNoise, kInit
  };
  static uint64_t stream(Purpose p, int cam, int64_t index);
  // Initial weights: layer `layer` of module `module` draws from stream(kInit, module, layer):
  // camera c's convs (module c, layers 0..), its critic trunk (kCriticTrunk), its actor trunk
  // (kActorTrunk); the actor MLP and the Q heads (kActorModule, kQ1Module, kQ2Module).
  static constexpr int kActorModule = 0x80, kQ1Module = 0x81, kQ2Module = 0x82;
  static constexpr int64_t kCriticTrunk = 0x10000, kActorTrunk = 0x10001;

 private:
  struct Camera;
  struct Batch;
  void represent(float* repr, const float* z, const float* p, int n, bool repeat_p) const;

  DrqConfig config_;
  int repr_dim_ = 0, p_cols_ = 0;
  std::vector<std::unique_ptr<Camera>> cams_;
  ParamStore actor_ps_, critic_ps_, critic_target_ps_, alpha_ps_;
  std::unique_ptr<Mlp> actor_, q1_, q2_, q1_t_, q2_t_;
  std::unique_ptr<Batch> batch_;
};

}  // namespace hands::learn
