// DAC (Kostrikov et al. 2019, "Discriminator-Actor-Critic"): off-policy adversarial imitation with
// a TD3-like deterministic learner and DrQ-style augmentation, images only, the paper's third
// learning paradigm (Section 3, Figure 5; CUBE.md section 8). The authors published no code:
// every choice below the paper does not fix is named in the README's DAC section and is a key.
//
//   per camera: one conv encoder (4 x 3x3 / 32, strides 2,1,1,1) + trunk (Linear -> LayerNorm ->
//     tanh, feature_dim 64), shared by discriminator, actor and critic, with a soft-updated target
//     copy for the critic target;
//   repr = [z_0 | ... | absorbing flag] (the flag column only with absorbing states; an absorbing
//     state's features are 0 and its flag 1);
//   discriminator h(repr, a) = MLP(R + A -> 128 -> 128 -> 1) (logit), D = sigmoid(h);
//   actor pi(repr) = tanh(MLP(R -> 256 -> 256 -> A)), deterministic; target copy;
//   critic: two MLPs(R + A -> 256 -> 256 -> 1); target copies.
//
//   update(): B policy transitions from the replay and B expert transitions from the demos
//   (absorbing transitions mixed in at their DAC frequency, see gather) -> one random shift each
//   of obs, next obs and expert obs -> features (online encoder for obs and expert obs, target
//   encoder for next obs)
//   -> discriminator step on mean softplus(-h(expert)) + mean softplus(h(policy))
//      + gp_weight mean (|grad_x h(x_mix)| - 1)^2, x_mix = u x_expert + (1 - u) x_policy, u ~ U(0,1)
//      per row, on detached features (the penalty's parameter gradient in closed form:
//      gradient_penalty())
//   -> reward r = log D - log(1 - D) = h(policy) from the updated discriminator
//   -> y = r + gamma min Q'(repr', clip(pi'(repr') + clip(target_noise eps, +-target_clip), +-1))
//   -> critic + encoder step on MSE(Q1, y) + MSE(Q2, y)
//   -> every actor_every updates: actor step on -mean Q1(repr, pi(repr)), repr detached (the
//      actor never trains the encoder)
//   -> every target_every updates: soft update (tau) of the target encoder, critic and actor.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.hpp"
#include "learn/agents/learner.hpp"
#include "learn/nn/layers.hpp"
#include "learn/nn/params.hpp"
#include "learn/replay/demos.hpp"
#include "learn/replay/replay.hpp"

namespace hands::learn {

struct DacConfig {
  std::string name = "h";            // preset name
  std::vector<std::string> cameras;  // one encoder per camera, in replay/obs camera order
  int height = 84, width = 84, frame_stack = 3, action_dim = 4;
  int feature_dim = 64, actor_hidden = 256, critic_hidden = 256, disc_hidden = 128;
  int encoder_layers = 4, filters = 32;
  int batch = 512;                   // policy rows; the discriminator also takes as many expert rows
  double lr = 1e-3;                  // every optimiser
  float tau = 0.01f, gamma = 0.99f;
  float expl_std = 0.1f;             // acting: clip(pi + N(0, expl_std^2), +-1) (TD3's 0.1)
  float target_noise = 0.2f, target_clip = 0.5f;  // TD3 target policy smoothing
  int actor_every = 2, target_every = 2;          // TD3's delayed updates, in updates
  float gp_weight = 10.f;            // DAC's lambda
  bool absorbing = true;             // DAC's absorbing states for terminal transitions
  bool augment = true;               // random shifts of +-4 px
  int max_act_batch = 64;
  uint64_t seed = 1;
  kernels::Precision precision = kernels::Precision::fp32;  // the encoder's and the heads' products
};

// The cameras of the presets h, 3 and h+3; throws ArgError("agent", ...) for another name.
DacConfig dac_preset(const std::string& name);
std::vector<std::string> dac_preset_names();

// The WGAN-GP / DAC gradient penalty of the MLP h (in -> H1 -> H2 -> 1, ReLU) at the n rows of x:
//   P = lambda / n * sum_i (|grad_x h(x_i)| - 1)^2,
// and its gradient with respect to the MLP's weights accumulated (+=) into ps's gradients, in
// closed form (the double backward by hand: with ReLU masks m1, m2 fixed almost everywhere,
//   g = W1^T (m1 . W2^T (m2 . w3)); for v = dP/dg, dP/dW1 = d1 v^T, dP/dW2 = d2 p1^T,
//   dP/dw3 = p2, with d2 = m2 . w3, d1 = m1 . W2^T d2, p1 = m1 . W1 v, p2 = m2 . W2 p1;
// the biases get none). `acts` must hold at least n rows. Returns P; grad_norm_mean (if not null)
// gets mean_i |grad_x h(x_i)|. fp32 whatever the MLP's precision.
double gradient_penalty(const Mlp& mlp, ParamStore& ps, Mlp::Acts& acts, const float* x, int n,
                        float lambda, double* grad_norm_mean = nullptr);
// The discriminator objective mean softplus(-h(x_e)) + mean softplus(h(x_p)) (+ the penalty at
// x_mix when lambda > 0) and its gradient accumulated into ps (the caller zeroes). x_e, x_p,
// x_mix are (n, in); acts must hold 2n rows, gp_acts n rows.
struct DiscLoss {
  double loss = 0, bce = 0, penalty = 0, grad_norm = 0, expert_d = 0, policy_d = 0;
};
DiscLoss discriminator_loss_backward(const Mlp& mlp, ParamStore& ps, Mlp::Acts& acts, Mlp::Acts& gp_acts,
                                     const float* x_e, const float* x_p, const float* x_mix, int n,
                                     float lambda, std::vector<float>& scratch);

struct DacMetrics {
  double disc_loss = 0, penalty = 0, grad_norm = 0, expert_d = 0, policy_d = 0, reward_mean = 0;
  double critic_loss = 0, q_mean = 0, target_mean = 0, actor_loss = 0;
  double absorbing_policy = 0, absorbing_expert = 0;  // fractions of absorbing rows
  bool actor_step = false, target_step = false;
};

class DacAgent final : public Learner {
 public:
  DacAgent(const DacConfig& config, const Demos& demos);
  ~DacAgent() override;
  DacAgent(const DacAgent&) = delete;
  DacAgent& operator=(const DacAgent&) = delete;

  int num_cameras() const override { return static_cast<int>(config_.cameras.size()); }
  // eval: pi(repr); otherwise clip(pi + expl_std eps, +-1), eps from `counter`'s stream.
  void act(float* actions, const uint8_t* const* frames, const float* proprio, int n, int64_t step,
           bool eval, uint64_t counter) override;
  LearnerMetrics update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) override;
  float exploration_std(int64_t) const override { return config_.expl_std; }
  // encoder_<cam>..., actor, critic, discriminator, encoder_<cam>_target..., critic_target, actor_target.
  std::vector<ParamStore*> stores() override;
  std::vector<std::string> store_names() const override;
  double update_flops() const override;

  const DacConfig& config() const { return config_; }
  int repr_dim() const { return repr_dim_; }

  // The update's stages (public for tests and benchmarks).
  void gather(const Replay& replay, Rng& rng, int64_t update_index);
  DacMetrics update_from_batch(int64_t update_index);
  // Encodes the gathered batch (obs and expert obs with the online encoder, next obs with the
  // target encoder) into the representations the stages below read.
  void encode();
  // The discriminator objective at the encoded batch; gradient in its store (zeroed first).
  double disc_loss_backward(DacMetrics& m);
  void disc_step();
  // Rewards h(policy rows) and the critic target y (no gradient).
  void critic_target(DacMetrics& m);
  // The critic objective; gradients in the encoders' and critic's stores (zeroed first).
  double critic_loss_backward(DacMetrics& m);
  void critic_step();
  // -mean Q1(repr, pi(repr)) on the encoded (detached) batch; gradient in the actor store.
  double actor_loss_backward(DacMetrics& m);
  void actor_step();
  void soft_update();

  // The gathered batch, for the golden interchange (tools/interchange.hpp): per camera and kind
  // (kObs, kNext, kExpert) the augmented stacks (B, H, W, 3 Fs) the update encodes, the frames
  // gather cut them from (B * Fs pointers, sample b's stacked frame f at b * Fs + f, each a (3, H,
  // W) frame of the replay or the demos: valid until those change) and the shifts (B, 2) (dx, dy)
  // in [0, 2 kPad]; the rows' absorbing flags, actions, critic discounts, the target policy
  // smoothing normals and the penalty's mixing weights. Writing through them sets the batch
  // update_from_batch reads.
  enum Kind { kObs = 0, kNext = 1, kExpert = 2 };
  struct BatchInputs {
    std::vector<std::array<uint8_t*, 3>> images;               // [camera][kind]
    std::vector<std::array<const uint8_t* const*, 3>> frames;  // [camera][kind]
    std::vector<std::array<int*, 3>> shifts;                   // [camera][kind]
    float *obs_abs, *next_abs, *exp_abs;                       // (B)
    float *action, *exp_action;                                // (B, A); absorbing rows 0
    float* discount;                                           // (B)
    float* eps_target;                                         // (B, A) standard normals
    float* mix;                                                // (B) u of x_mix = u x_e + (1 - u) x_p
  };
  BatchInputs batch_inputs();
  static constexpr int kPad = 4;  // DrQ's random shifts of +-4 pixels

  // Layers, for tests and the golden interchange. Stores are indexed as stores(); camera c's
  // encoder and trunk live in store c, their target copies (the same layout) in store C + 3 + c.
  const Encoder& encoder(int cam) const;
  const Trunk& trunk(int cam) const;
  const Mlp& actor() const { return *actor_; }
  const Mlp& disc() const { return *disc_; }
  const Mlp& q(int head) const { return head ? *q2_ : *q1_; }
  // Whether the transition (env, seq) of the replay leads to a terminal observation (the task
  // ended the episode: the cube suite's success; Replay::terminal), i.e. to the absorbing state.
  bool terminal_transition(const Replay& replay, int env, int64_t seq) const;

  enum Purpose : uint64_t {
    kAugObs = 1, kAugNext, kAugExpert, kTargetNoise, kMix, kActNoise, kInit, kSample
  };
  static uint64_t stream(Purpose p, int cam, int64_t index);
  static constexpr int kActorModule = 0x80, kQ1Module = 0x81, kQ2Module = 0x82, kDiscModule = 0x83;
  static constexpr int64_t kTrunk = 0x10000;

 private:
  struct Camera;
  struct Batch;
  void represent(float* repr, const float* z, const float* flag, int n) const;

  DacConfig config_;
  const Demos& demos_;
  std::vector<int> demo_cams_;          // per camera, its index in the demos
  std::vector<int> demo_terminal_eps_;  // episodes with terminal = 1
  std::vector<std::pair<int, int>> demo_index_;  // (episode, t) per expert transition
  int repr_dim_ = 0;
  std::vector<std::unique_ptr<Camera>> cams_;
  ParamStore actor_ps_, critic_ps_, disc_ps_, critic_target_ps_, actor_target_ps_;
  std::unique_ptr<Mlp> actor_, q1_, q2_, disc_, q1_t_, q2_t_, actor_t_;
  std::unique_ptr<Batch> batch_;
};

}  // namespace hands::learn
