#include "learn/agents/drqv2.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "core/error.hpp"
#include "learn/kernels/profile.hpp"

namespace hands::learn {

namespace kn = hands::kernels;

namespace {

constexpr int kPad = 4;  // DrQ-v2's random-shift padding

}  // namespace

// ---- presets ------------------------------------------------------------------------------------

TaskRegularisers task_regularisers(const std::string& task) {
  TaskRegularisers r;
  // beta_3 (Table 8): 500 for soccer and peg-insert-side-hard, 10 otherwise; the rotated
  // peg-insert-side variants 50 (gripper) and 1 (peg).
  if (task == "soccer" || task == "peg-insert-side-hard") r.beta3 = 500;
  if (task == "peg-insert-side-rot-gripper") r.beta3 = 50;
  if (task == "peg-insert-side-rot-peg") r.beta3 = 1;
  // beta_h: 0.1 for button-press, reach-hard, soccer; 0.001 otherwise.
  r.beta_h = (task == "button-press" || task == "reach-hard" || task == "soccer") ? 0.1f : 0.001f;
  // 3'+3+p+VIB(z_3): 0 for handle-press-side, 500 soccer, 1 others.
  r.beta3_alt = task == "handle-press-side" ? 0.f : task == "soccer" ? 500.f : 1.f;
  r.alpha3 = 1e8f;
  return r;
}

std::vector<std::string> agent_preset_names() {
  return {"h+p", "3+p", "h+3+p", "h+3+p+vib3", "h+3+p+vibh+vib3", "3'+3+p+vib3", "h+3+p+l2", "p"};
}

AgentSpec agent_preset(const std::string& name, const TaskRegularisers& reg) {
  AgentSpec s;
  s.name = name;
  if (name == "h+p") {
    s.cameras = {"h"};
  } else if (name == "3+p") {
    s.cameras = {"3"};
  } else if (name == "h+3+p") {
    s.cameras = {"h", "3"};
  } else if (name == "h+3+p+vib3") {
    s.cameras = {"h", "3"};
    s.vib_beta = {-1, reg.beta3};
  } else if (name == "h+3+p+vibh+vib3") {
    s.cameras = {"h", "3"};
    s.vib_beta = {reg.beta_h, reg.beta3};
  } else if (name == "3'+3+p+vib3") {
    s.cameras = {"3'", "3"};
    s.vib_beta = {-1, reg.beta3_alt};
  } else if (name == "h+3+p+l2") {
    s.cameras = {"h", "3"};
    s.l2_from = 1;
    s.l2_to = 0;
    s.l2_alpha = reg.alpha3;
  } else if (name == "p") {
    s.cameras = {};
  } else {
    std::string all;
    for (const auto& n : agent_preset_names()) all += (all.empty() ? "" : ", ") + n;
    throw ArgError("agent", "unknown agent '" + name + "' (known: " + all + ")");
  }
  if (s.vib_beta.empty()) s.vib_beta.assign(s.cameras.size(), -1.f);
  return s;
}

// ---- state --------------------------------------------------------------------------------------

// One camera's encoder + trunk, its optimiser state and its activations.
struct Agent::Camera {
  int index = 0;
  float beta = -1;  // VIB weight, < 0: no VIB
  bool vib() const { return beta >= 0; }
  ParamStore ps;
  std::unique_ptr<Encoder> enc;
  std::unique_ptr<Trunk> trunk;
  std::unique_ptr<Encoder::Acts> enc_acts, act_enc_acts;
  std::unique_ptr<Trunk::Acts> trunk_acts, act_trunk_acts;
  std::vector<uint8_t> obs_u8, next_u8, act_u8;  // (B, H, W, 3F) augmented stacks
  std::vector<float> eps, act_eps;               // (B, F), (n, F) VIB noise
  std::vector<float> dt, denc;                   // (B, trunk width), (B, encoder out)
};

// The sampled batch and the update's intermediate arrays.
struct Agent::Batch {
  int n = 0;
  std::vector<ReplaySample> idx;          // (B)
  std::vector<const uint8_t*> frames;     // (B, F)
  std::vector<int> shifts;                // (B, 2)
  std::vector<float> p_obs, p_next;       // (B, F * P)
  std::vector<float> action, reward;      // (B, A), (B)
  std::vector<float> discount;            // (B) bootstrap discount: g^nstep, 0 at a terminal
  std::vector<float> repr, repr_next;     // (B, R)
  std::vector<float> z;                   // (C, B, F) per-camera features of obs
  std::vector<float> z_next;              // (C, B, F)
  std::vector<float> dz;                  // (C, B, F)
  std::vector<float> x, dx1, dx2;         // (B, R + A)
  std::vector<float> mu, a, da;           // (B, A)
  std::vector<float> q1, q2, qmin, y, dq1, dq2, dmin;  // (B)
  std::unique_ptr<Mlp::Acts> actor_acts, q1_acts, q2_acts;
};

struct Agent::ActState {
  std::vector<float> z;     // (C, n, F)
  std::vector<float> repr;  // (n, R)
  std::vector<float> mu;    // (n, A)
  std::vector<int> shifts;  // (n, 2), all = pad: the centre crop
  std::unique_ptr<Mlp::Acts> actor_acts;
};

Agent::Agent(const AgentConfig& config) : config_(config) {
  const AgentSpec& spec = config_.spec;
  const int F = config_.feature_dim, B = config_.batch, C = num_cameras();
  const int stack = config_.frame_stack;
  if (spec.vib_beta.size() != spec.cameras.size()) throw Error("agent: vib_beta per camera");
  // The init stream scheme (init_stream) has room for this many cameras and conv layers.
  if (C >= kActorModule || config_.encoder_layers >= kTrunkLayer) {
    throw Error("agent: too many cameras or encoder layers");
  }
  repr_dim_ = C * F + (spec.proprio ? stack * config_.proprio_dim : 0);
  if (repr_dim_ == 0) throw Error("agent: no cameras and no proprioception: nothing to act on");
  const kn::Precision prec = config_.precision;
  if (prec == kn::Precision::bf16 && !kn::bf16_supported(kn::table())) {
    const bool cpu = kn::isa_supported(kn::Isa::avx512bf16);
    throw Error(std::string("precision=bf16: ") +
                (cpu ? "this CPU has bf16 kernels but HANDS_KERNELS selects the '" +
                           std::string(kn::table().name) +
                           "' table, which has none (unset HANDS_KERNELS or use avx512bf16|amx)"
                     : "this CPU has neither AVX512_BF16 nor AMX (kernels: " +
                           std::string(kn::table().name) + "); use precision=fp32"));
  }

  Encoder::Config ec;
  ec.height = config_.height;
  ec.width = config_.width;
  ec.channels = 3 * stack;
  ec.filters = config_.filters;
  ec.layers = config_.encoder_layers;
  ec.precision = prec;
  const size_t img = static_cast<size_t>(config_.height) * config_.width * 3 * stack;
  for (int c = 0; c < C; ++c) {
    auto cam = std::make_unique<Camera>();
    cam->index = c;
    cam->beta = spec.vib_beta[c];
    cam->enc = std::make_unique<Encoder>(cam->ps, ec);
    const int width = cam->vib() ? 2 * F : F;
    cam->trunk = std::make_unique<Trunk>(cam->ps, cam->enc->out_dim(), width, prec);
    cam->ps.finalize();
    cam->enc->init(cam->ps, config_.seed, init_stream(c, 0));
    cam->trunk->init(cam->ps, config_.seed, init_stream(c, kTrunkLayer));
    cam->enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, B);
    cam->act_enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, config_.max_act_batch);
    cam->trunk_acts = std::make_unique<Trunk::Acts>(*cam->trunk, B);
    cam->act_trunk_acts = std::make_unique<Trunk::Acts>(*cam->trunk, config_.max_act_batch);
    cam->obs_u8.resize(B * img);
    cam->next_u8.resize(B * img);
    cam->act_u8.resize(static_cast<size_t>(config_.max_act_batch) * img);
    cam->eps.resize(static_cast<size_t>(B) * F);
    cam->act_eps.resize(static_cast<size_t>(config_.max_act_batch) * F);
    cam->dt.resize(static_cast<size_t>(B) * width);
    cam->denc.resize(static_cast<size_t>(B) * cam->enc->out_dim());
    cams_.push_back(std::move(cam));
  }
  const int A = config_.action_dim, H = config_.hidden;
  actor_ = std::make_unique<Mlp>(actor_ps_, repr_dim_, H, A, prec);
  actor_ps_.finalize();
  actor_->init(actor_ps_, config_.seed, init_stream(kActorModule, 0));
  q1_ = std::make_unique<Mlp>(critic_ps_, repr_dim_ + A, H, 1, prec);
  q2_ = std::make_unique<Mlp>(critic_ps_, repr_dim_ + A, H, 1, prec);
  critic_ps_.finalize();
  q1_->init(critic_ps_, config_.seed, init_stream(kQ1Module, 0));
  q2_->init(critic_ps_, config_.seed, init_stream(kQ2Module, 0));
  q1_t_ = std::make_unique<Mlp>(target_ps_, repr_dim_ + A, H, 1, prec);
  q2_t_ = std::make_unique<Mlp>(target_ps_, repr_dim_ + A, H, 1, prec);
  target_ps_.finalize();
  target_ps_.copy_params_from(critic_ps_);

  batch_ = std::make_unique<Batch>();
  Batch& b = *batch_;
  b.n = B;
  b.idx.resize(B);
  b.frames.resize(static_cast<size_t>(B) * stack);
  b.shifts.resize(2 * static_cast<size_t>(B));
  b.p_obs.resize(static_cast<size_t>(B) * stack * config_.proprio_dim);
  b.p_next.resize(b.p_obs.size());
  b.action.resize(static_cast<size_t>(B) * A);
  b.reward.resize(B);
  b.discount.resize(B);
  b.repr.resize(static_cast<size_t>(B) * repr_dim_);
  b.repr_next.resize(b.repr.size());
  b.z.resize(static_cast<size_t>(std::max(C, 1)) * B * F);
  b.z_next.resize(b.z.size());
  b.dz.resize(b.z.size());
  b.x.resize(static_cast<size_t>(B) * (repr_dim_ + A));
  b.dx1.resize(b.x.size());
  b.dx2.resize(b.x.size());
  b.mu.resize(static_cast<size_t>(B) * A);
  b.a.resize(b.mu.size());
  b.da.resize(b.mu.size());
  for (auto* v : {&b.q1, &b.q2, &b.qmin, &b.y, &b.dq1, &b.dq2, &b.dmin}) v->resize(B);
  b.actor_acts = std::make_unique<Mlp::Acts>(*actor_, B);
  b.q1_acts = std::make_unique<Mlp::Acts>(*q1_, B);
  b.q2_acts = std::make_unique<Mlp::Acts>(*q2_, B);

  act_ = std::make_unique<ActState>();
  const int n = config_.max_act_batch;
  act_->z.resize(static_cast<size_t>(std::max(C, 1)) * n * F);
  act_->repr.resize(static_cast<size_t>(n) * repr_dim_);
  act_->mu.resize(static_cast<size_t>(n) * A);
  act_->shifts.assign(2 * static_cast<size_t>(n), kPad);
  act_->actor_acts = std::make_unique<Mlp::Acts>(*actor_, n);
}

Agent::~Agent() = default;

float Agent::stddev(int64_t step) const {
  const double t = std::clamp(static_cast<double>(step) / static_cast<double>(config_.std_steps), 0.0, 1.0);
  return static_cast<float>(config_.std_init + t * (config_.std_final - config_.std_init));
}

std::vector<ParamStore*> Agent::stores() {
  std::vector<ParamStore*> out;
  for (auto& c : cams_) out.push_back(&c->ps);
  out.push_back(&actor_ps_);
  out.push_back(&critic_ps_);
  out.push_back(&target_ps_);
  return out;
}

std::vector<std::string> Agent::store_names() const {
  std::vector<std::string> out;
  for (const auto& cam : config_.spec.cameras) out.push_back("encoder_" + (cam == "3'" ? std::string("3p") : cam));
  out.insert(out.end(), {"actor", "critic", "critic_target"});
  return out;
}

// Random streams: (purpose, camera, update) -> one Philox stream each, so every draw depends only
// on the seed and on which update / act call it belongs to.
uint64_t Agent::stream(Purpose p, int cam, int64_t index) {
  return (uint64_t{p} << 56) | (uint64_t(cam & 0xff) << 48) | (uint64_t(index) & ((1ull << 48) - 1));
}

const Encoder& Agent::encoder(int cam) const { return *cams_.at(cam)->enc; }
const Trunk& Agent::trunk(int cam) const { return *cams_.at(cam)->trunk; }

Agent::BatchInputs Agent::batch_inputs() {
  Batch& b = *batch_;
  BatchInputs in{{}, {}, b.p_obs.data(), b.p_next.data(), b.action.data(), b.reward.data(), b.discount.data()};
  for (auto& cam : cams_) {
    in.obs.push_back(cam->obs_u8.data());
    in.next.push_back(cam->next_u8.data());
  }
  return in;
}

// ---- stages -------------------------------------------------------------------------------------

// Encoder -> trunk (-> VIB sample) for n stacks; z (n, F).
void Agent::encode(Camera& cam, const uint8_t* obs, int n, bool train_acts, uint64_t noise_stream,
                   float* z) {
  const int F = config_.feature_dim;
  Encoder::Acts& ea = train_acts ? *cam.enc_acts : *cam.act_enc_acts;
  Trunk::Acts& ta = train_acts ? *cam.trunk_acts : *cam.act_trunk_acts;
  const float* f = cam.enc->forward(cam.ps, ea, obs, n);
  const float* t = cam.trunk->forward(cam.ps, ta, f, n);
  if (!cam.vib()) {
    std::memcpy(z, t, sizeof(float) * n * F);
    return;
  }
  // z = mu + exp(log_std) * eps, the trunk's output split into [mu | log_std].
  float* eps = train_acts ? cam.eps.data() : cam.act_eps.data();
  kn::normal_fill(eps, static_cast<size_t>(n) * F, config_.seed, noise_stream, 0);
  for (int i = 0; i < n; ++i) {
    const float* row = t + static_cast<size_t>(i) * 2 * F;
    for (int j = 0; j < F; ++j) {
      z[static_cast<size_t>(i) * F + j] = row[j] + std::exp(row[F + j]) * eps[static_cast<size_t>(i) * F + j];
    }
  }
}

// dz (B, F) -> trunk -> encoder, adding the VIB's KL gradient; accumulates parameter grads.
void Agent::encode_backward(Camera& cam, const float* dz, int n, UpdateMetrics& m) {
  const int F = config_.feature_dim;
  const float* t = cam.trunk_acts->z.data();  // the trunk output of the obs forward
  if (cam.vib()) {
    // Loss += beta * mean_b sum_d KL(N(mu, s^2) || N(0, 1)), KL = (mu^2 + s^2 - 1) / 2 - log s.
    const float w = cam.beta / static_cast<float>(n);
    double kl = 0;
    for (int i = 0; i < n; ++i) {
      const float* row = t + static_cast<size_t>(i) * 2 * F;
      float* d = cam.dt.data() + static_cast<size_t>(i) * 2 * F;
      for (int j = 0; j < F; ++j) {
        const float mu = row[j], ls = row[F + j], s = std::exp(ls);
        const float e = cam.eps[static_cast<size_t>(i) * F + j];
        const float g = dz[static_cast<size_t>(i) * F + j];
        kl += 0.5 * (double(mu) * mu + double(s) * s - 1.0) - ls;
        d[j] = g + w * mu;
        d[F + j] = g * s * e + w * (s * s - 1.f);
      }
    }
    m.kl += kl / n;
    m.kl_weighted += cam.beta * kl / n;
  } else {
    std::memcpy(cam.dt.data(), dz, sizeof(float) * n * F);
  }
  cam.trunk->backward(cam.ps, *cam.trunk_acts, cam.dt.data(), cam.denc.data());
  cam.enc->backward(cam.ps, *cam.enc_acts, cam.denc.data());
}

void Agent::critic_forward(const float* x, int n, float* q1, float* q2, bool target) {
  Batch& b = *batch_;
  const ParamStore& ps = target ? target_ps_ : critic_ps_;
  const Mlp& m1 = target ? *q1_t_ : *q1_;
  const Mlp& m2 = target ? *q2_t_ : *q2_;
  std::memcpy(q1, m1.forward(ps, *b.q1_acts, x, n), sizeof(float) * n);
  std::memcpy(q2, m2.forward(ps, *b.q2_acts, x, n), sizeof(float) * n);
}

// Sample a batch, gather its stacks from the replay and augment them (random shift per sample,
// axis and camera, independently for obs and next obs).
void Agent::gather(const Replay& replay, Rng& rng, int64_t update_index) {
  const kn::profile::Scope timer("gather+augment");
  Batch& b = *batch_;
  const int B = b.n, Fs = config_.frame_stack, P = config_.proprio_dim, A = config_.action_dim;
  replay.sample(rng, B, b.idx.data());
  for (auto& cam : cams_) {
    for (int which = 0; which < 2; ++which) {
      for (int i = 0; i < B; ++i) {
        const int64_t seq = which == 0 ? b.idx[i].seq : replay.next_seq(b.idx[i].env, b.idx[i].seq);
        for (int f = 0; f < Fs; ++f) {
          b.frames[static_cast<size_t>(i) * Fs + f] = replay.stack_frame(b.idx[i].env, seq, cam->index, f);
        }
      }
      kn::draw_shifts(b.shifts.data(), B, kPad, config_.seed,
                      stream(which == 0 ? kAugObs : kAugNext, cam->index, update_index), 0);
      kn::random_shift_u8(which == 0 ? cam->obs_u8.data() : cam->next_u8.data(), b.frames.data(),
                          b.shifts.data(), B, Fs, config_.height, config_.width, kPad);
    }
  }
  for (int i = 0; i < B; ++i) {
    const auto [env, seq] = b.idx[i];
    for (int f = 0; f < Fs; ++f) {
      std::memcpy(&b.p_obs[(static_cast<size_t>(i) * Fs + f) * P], replay.stack_proprio(env, seq, f), sizeof(float) * P);
      std::memcpy(&b.p_next[(static_cast<size_t>(i) * Fs + f) * P],
                  replay.stack_proprio(env, replay.next_seq(env, seq), f), sizeof(float) * P);
    }
    std::memcpy(&b.action[static_cast<size_t>(i) * A], replay.action(env, seq), sizeof(float) * A);
    b.reward[i] = replay.nstep_reward(env, seq);
    b.discount[i] = replay.discount(env, seq);  // 0 at a terminal (the cube suite's success)
  }
}

UpdateMetrics Agent::update(const Replay& replay, Rng& rng, int64_t step, int64_t update_index) {
  gather(replay, rng, update_index);
  return update_from_batch(step, update_index);
}

UpdateMetrics Agent::update_from_batch(int64_t step, int64_t update_index) {
  UpdateMetrics m;
  update_critic(step, update_index, m);
  update_actor(step, update_index, m);
  const kn::profile::Scope timer("target soft update");
  target_ps_.soft_update_from(critic_ps_, config_.tau);
  return m;
}

namespace {
// repr (n, R) = [z_0 | z_1 | ... | p] per row.
void build_repr(float* repr, const float* z, int cams, const float* p, int p_cols, int n, int F) {
  std::vector<kn::ConcatPart> parts;
  for (int c = 0; c < cams; ++c) parts.push_back({z + static_cast<size_t>(c) * n * F, F});
  if (p_cols > 0) parts.push_back({p, p_cols});
  kn::concat_rows(repr, parts.data(), static_cast<int>(parts.size()), n);
}
}  // namespace

void Agent::update_critic(int64_t step, int64_t update_index, UpdateMetrics& m) {
  critic_target(step, update_index, m);
  critic_loss_backward(update_index, m);
  const kn::AdamConfig adam{config_.lr, 0.9, 0.999, 1e-8};
  const kn::profile::Scope timer("adam");
  critic_ps_.adam_step(adam);
  for (auto& cam : cams_) cam->ps.adam_step(adam);
}

void Agent::critic_target(int64_t step, int64_t update_index, UpdateMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  const int C = num_cameras();
  const int p_cols = config_.spec.proprio ? config_.frame_stack * config_.proprio_dim : 0;
  const float sigma = stddev(step);

  // Target: y = R_n + g^n min(Q1', Q2')(z', a'), a' = mu(z') + clip(N(0, s^2), +-0.3); z' from
  // the online encoders without gradient (encoded first: the obs forward below keeps its acts).
  for (auto& cam : cams_) {
    encode(*cam, cam->next_u8.data(), B, true, stream(kVibNext, cam->index, update_index),
           b.z_next.data() + static_cast<size_t>(cam->index) * B * F);
  }
  build_repr(b.repr_next.data(), b.z_next.data(), C, b.p_next.data(), p_cols, B, F);
  const float* mu_raw = actor_->forward(actor_ps_, *b.actor_acts, b.repr_next.data(), B);
  kn::tanh_forward(b.mu.data(), mu_raw, static_cast<size_t>(B) * A);
  kn::policy_sample(b.a.data(), b.mu.data(), sigma, config_.std_clip, static_cast<size_t>(B) * A,
                    config_.seed, stream(kTargetNoise, 0, update_index), 0);
  {
    const kn::ConcatPart parts[2] = {{b.repr_next.data(), R}, {b.a.data(), A}};
    kn::concat_rows(b.x.data(), parts, 2, B);
  }
  critic_forward(b.x.data(), B, b.q1.data(), b.q2.data(), true);
  kn::min_forward(b.qmin.data(), b.q1.data(), b.q2.data(), B);
  double target_sum = 0;
  for (int i = 0; i < B; ++i) {
    b.y[i] = b.reward[i] + b.discount[i] * b.qmin[i];
    target_sum += b.y[i];
  }
  m.target_mean = target_sum / B;
}

double Agent::critic_loss_backward(int64_t update_index, UpdateMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  const int C = num_cameras();
  const int p_cols = config_.spec.proprio ? config_.frame_stack * config_.proprio_dim : 0;
  // Critic loss on the augmented obs; its gradient flows into the encoders.
  for (auto& cam : cams_) {
    encode(*cam, cam->obs_u8.data(), B, true, stream(kVibObs, cam->index, update_index),
           b.z.data() + static_cast<size_t>(cam->index) * B * F);
  }
  build_repr(b.repr.data(), b.z.data(), C, b.p_obs.data(), p_cols, B, F);
  {
    const kn::ConcatPart parts[2] = {{b.repr.data(), R}, {b.action.data(), A}};
    kn::concat_rows(b.x.data(), parts, 2, B);
  }
  critic_forward(b.x.data(), B, b.q1.data(), b.q2.data(), false);
  std::fill(b.dq1.begin(), b.dq1.end(), 0.f);
  std::fill(b.dq2.begin(), b.dq2.end(), 0.f);
  m.critic_loss = kn::mse_loss(b.dq1.data(), b.q1.data(), b.y.data(), B) +
                  kn::mse_loss(b.dq2.data(), b.q2.data(), b.y.data(), B);
  double q_sum = 0;
  for (int i = 0; i < B; ++i) q_sum += 0.5 * (b.q1[i] + b.q2[i]);
  m.q_mean = q_sum / B;

  critic_ps_.zero_grad();
  for (auto& cam : cams_) cam->ps.zero_grad();
  // Each head's Acts hold its online forward on (z, a) (the target pass before it is overwritten).
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  q2_->backward(critic_ps_, *b.q2_acts, b.dq2.data(), b.dx2.data());
  for (size_t i = 0; i < b.dx1.size(); ++i) b.dx1[i] += b.dx2[i];
  if (C > 0) {
    std::vector<kn::ConcatGrad> parts;
    for (int c = 0; c < C; ++c) parts.push_back({b.dz.data() + static_cast<size_t>(c) * B * F, F});
    if (p_cols > 0) parts.push_back({nullptr, p_cols});
    parts.push_back({nullptr, A});
    kn::concat_rows_backward(parts.data(), static_cast<int>(parts.size()), b.dx1.data(), B);
    // l2(z_from -> stopgrad z_to) as the authors' code (meta_drqv2.py update_critic): rows of
    // both normalised to unit length, (alpha / B) * mean((z^_from - z^_to)^2) added to the
    // critic loss, the gradient through the normalisation into z_from only. Their second, equal
    // term on next_obs is computed without gradient, so it changes only their logged loss and
    // is left out.
    const AgentSpec& s = config_.spec;
    if (s.l2_from >= 0) {
      const size_t n = static_cast<size_t>(B) * F;
      const float w = s.l2_alpha / static_cast<float>(B);
      m.l2 = kn::normalized_mse_loss(b.dz.data() + s.l2_from * n, b.z.data() + s.l2_from * n,
                                     b.z.data() + s.l2_to * n, B, F, w);
      m.l2_weighted = w * m.l2;
    }
    for (auto& cam : cams_) {
      encode_backward(*cam, b.dz.data() + static_cast<size_t>(cam->index) * B * F, B, m);
    }
  }
  return m.critic_loss + m.l2_weighted + m.kl_weighted;
}

void Agent::update_actor(int64_t step, int64_t update_index, UpdateMetrics& m) {
  actor_loss_backward(step, update_index, m);
  const kn::profile::Scope timer("adam");
  actor_ps_.adam_step(kn::AdamConfig{config_.lr, 0.9, 0.999, 1e-8});
}

double Agent::actor_loss_backward(int64_t step, int64_t update_index, UpdateMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, A = config_.action_dim, R = repr_dim_;
  // -min(Q1, Q2)(z.detach(), a), a = mu(z) + clip(N(0, s^2), +-0.3) (straight-through clamp);
  // z is the obs representation computed for the critic step.
  const float* mu_raw = actor_->forward(actor_ps_, *b.actor_acts, b.repr.data(), B);
  kn::tanh_forward(b.mu.data(), mu_raw, static_cast<size_t>(B) * A);
  kn::policy_sample(b.a.data(), b.mu.data(), stddev(step), config_.std_clip,
                    static_cast<size_t>(B) * A, config_.seed, stream(kActorNoise, 0, update_index), 0);
  const kn::ConcatPart parts[2] = {{b.repr.data(), R}, {b.a.data(), A}};
  kn::concat_rows(b.x.data(), parts, 2, B);
  critic_forward(b.x.data(), B, b.q1.data(), b.q2.data(), false);
  kn::min_forward(b.qmin.data(), b.q1.data(), b.q2.data(), B);
  double loss = 0;
  for (int i = 0; i < B; ++i) loss -= b.qmin[i];
  m.actor_loss = loss / B;
  std::fill(b.dmin.begin(), b.dmin.end(), -1.f / static_cast<float>(B));
  std::fill(b.dq1.begin(), b.dq1.end(), 0.f);
  std::fill(b.dq2.begin(), b.dq2.end(), 0.f);
  kn::min_backward(b.dq1.data(), b.dq2.data(), b.dmin.data(), b.q1.data(), b.q2.data(), B);
  // Through the critic to its action input (the critic's own gradients are discarded: they are
  // zeroed before the next critic step).
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  q2_->backward(critic_ps_, *b.q2_acts, b.dq2.data(), b.dx2.data());
  std::vector<float>& da = b.da;
  for (int i = 0; i < B; ++i) {
    for (int j = 0; j < A; ++j) {
      const size_t at = static_cast<size_t>(i) * (R + A) + R + j;
      da[static_cast<size_t>(i) * A + j] = b.dx1[at] + b.dx2[at];
    }
  }
  kn::tanh_backward(da.data(), da.data(), b.mu.data(), da.size());
  actor_ps_.zero_grad();
  actor_->backward(actor_ps_, *b.actor_acts, da.data(), nullptr);
  return m.actor_loss;
}

// ---- acting -------------------------------------------------------------------------------------

void Agent::act(float* actions, const uint8_t* const* frames, const float* proprio, int n,
                int64_t step, bool eval, uint64_t counter) {
  if (n < 1 || n > config_.max_act_batch) {
    throw Error("agent: act() for " + std::to_string(n) + " envs, built for at most " +
                std::to_string(config_.max_act_batch));
  }
  const int C = num_cameras(), F = config_.feature_dim, Fs = config_.frame_stack;
  const int A = config_.action_dim;
  std::vector<const uint8_t*> ptrs(static_cast<size_t>(n) * Fs);
  for (auto& cam : cams_) {
    for (int e = 0; e < n; ++e) {
      for (int f = 0; f < Fs; ++f) {
        ptrs[static_cast<size_t>(e) * Fs + f] = frames[(static_cast<size_t>(e) * C + cam->index) * Fs + f];
      }
    }
    // No augmentation when acting: the shift of `pad` is the centre crop, i.e. the frame itself.
    kn::random_shift_u8(cam->act_u8.data(), ptrs.data(), act_->shifts.data(), n, Fs,
                        config_.height, config_.width, kPad);
    encode(*cam, cam->act_u8.data(), n, false, stream(kActVib, cam->index, static_cast<int64_t>(counter)),
           act_->z.data() + static_cast<size_t>(cam->index) * n * F);
  }
  const int p_cols = config_.spec.proprio ? Fs * config_.proprio_dim : 0;
  build_repr(act_->repr.data(), act_->z.data(), C, proprio, p_cols, n, F);
  const float* mu_raw = actor_->forward(actor_ps_, *act_->actor_acts, act_->repr.data(), n);
  kn::tanh_forward(act_->mu.data(), mu_raw, static_cast<size_t>(n) * A);
  if (eval) {
    std::memcpy(actions, act_->mu.data(), sizeof(float) * n * A);
  } else {
    kn::policy_sample(actions, act_->mu.data(), stddev(step), 0.f, static_cast<size_t>(n) * A,
                      config_.seed, stream(kActNoise, 0, static_cast<int64_t>(counter)), 0);
  }
}

double Agent::update_flops() const { return update_flops_executed(kn::ConvAlgo::direct); }

double Agent::update_flops_executed(kn::ConvAlgo algo) const {
  const int B = config_.batch;
  const kn::Precision p = config_.precision;
  double f = 0;
  for (const auto& cam : cams_) {
    const auto& convs = cam->enc->convs();
    for (size_t l = 0; l < convs.size(); ++l) {
      const auto& d = convs[l].dims;
      // The first layer (uint8 input) always runs direct.
      const kn::ConvAlgo a = l == 0 ? kn::ConvAlgo::direct : algo;
      // forward on obs and next obs, weight gradient, input gradient (not for the first layer)
      f += 2 * kn::conv3x3_flops(d, B, kn::ConvOp::forward, a, p) +
           kn::conv3x3_flops(d, B, kn::ConvOp::backward_weight, a, p);
      if (l > 0) f += kn::conv3x3_flops(d, B, kn::ConvOp::backward_input, a, p);
    }
    f += 2.0 * cam->trunk->in_dim() * cam->trunk->width() * B * 4;  // 2 fwd, dW, dX
  }
  const double H = config_.hidden, R = repr_dim_, A = config_.action_dim;
  const double actor = 2.0 * B * (R * H + H * H + H * A);
  const double head = 2.0 * B * ((R + A) * H + H * H + H);
  // actor: 2 forwards + backward (dW, dX); each head: target, critic fwd x2 + bwd, actor-loss
  // fwd x2 + bwd.
  f += actor * 4 + 2 * head * (1 + 2 + 2 + 2 + 2);
  return f;
}

}  // namespace hands::learn
