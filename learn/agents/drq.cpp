#include "learn/agents/drq.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "core/error.hpp"

namespace hands::learn {

namespace kn = hands::kernels;

namespace {

constexpr int kPad = 4;  // DrQ's ReplicationPad2d(4) + RandomCrop: shifts of +-4 pixels

size_t sz(int64_t v) { return static_cast<size_t>(v); }

}  // namespace

// ---- presets ------------------------------------------------------------------------------------

std::vector<std::string> drq_preset_names() { return {"h+p", "3+p", "h+3+p", "p"}; }

DrqConfig drq_preset(const std::string& name) {
  DrqConfig c;
  c.name = name;
  if (name == "h+p") {
    c.cameras = {"h"};
  } else if (name == "3+p") {
    c.cameras = {"3"};
  } else if (name == "h+3+p") {
    c.cameras = {"h", "3"};
  } else if (name == "p") {
    c.cameras = {};  // proprioception only: the blind baseline of the learning test
  } else {
    std::string all;
    for (const auto& n : drq_preset_names()) all += (all.empty() ? "" : ", ") + n;
    throw ArgError("agent", "unknown agent '" + name + "' for learner=drq (known: " + all + ")");
  }
  return c;
}

// ---- state --------------------------------------------------------------------------------------

// One camera: the shared convs with the critic trunk (the critic's optimiser), the actor trunk
// (in the actor's store), the target copy, activations and augmented stacks.
struct DrqAgent::Camera {
  int index = 0;
  ParamStore ps, target_ps;
  std::unique_ptr<Encoder> enc, target_enc;
  std::unique_ptr<Trunk> critic_trunk, actor_trunk, target_trunk;
  std::unique_ptr<Encoder::Acts> enc_acts, target_enc_acts, act_enc_acts;
  std::unique_ptr<Trunk::Acts> critic_acts, actor_acts, target_acts, act_actor_acts;
  std::vector<uint8_t> obs_u8, next_u8, act_u8;  // (2B, H, W, 3F) x 2, (n, H, W, 3F)
  std::vector<float> dt, denc;                   // (2B, F), (2B, encoder out)
};

struct DrqAgent::Batch {
  int n = 0;
  std::vector<ReplaySample> idx;                 // (B)
  std::vector<const uint8_t*> frames;            // (B, F)
  std::vector<int> shifts;                       // (B, 2)
  std::vector<float> p_obs, p_next;              // (B, F * P)
  std::vector<float> action, reward, discount;   // (B, A), (B), (B)
  std::vector<float> eps_target, eps_actor;      // (2B, A), (B, A)
  std::vector<float> z;                          // (C, 2B, F) per-camera features
  std::vector<float> dz;                         // (C, 2B, F)
  std::vector<float> repr;                       // (2B, R)
  std::vector<float> x, dx1, dx2;                // (2B, R + A)
  std::vector<float> drepr;                      // (B, R)
  std::vector<float> a, logp, u, std, draw;      // (2B, A), (2B), (B, A), (B, A), (B, 2A)
  std::vector<float> q1, q2, qmin, y2, y, yy, dq1, dq2, dmin;  // (2B) / (B)
  std::vector<float> da;                         // (B, A)
  std::unique_ptr<Mlp::Acts> actor_acts, q1_acts, q2_acts, act_actor_acts;
  std::vector<float> act_z, act_repr, act_eps, act_u;  // acting: (C, n, F), (n, R), (n, A), (n, A)
  std::vector<int> act_shifts;                   // (n, 2) all = pad: the frame itself
};

DrqAgent::DrqAgent(const DrqConfig& config) : config_(config) {
  const int F = config_.feature_dim, B = config_.batch, C = num_cameras();
  const int stack = config_.frame_stack, A = config_.action_dim, H = config_.hidden;
  if (C >= kActorModule || config_.encoder_layers >= kCriticTrunk) {
    throw Error("drq: too many cameras or encoder layers");
  }
  if (config_.timeout_terminal && config_.episode_steps < 1) {
    throw Error("drq: timeout_terminal needs the episode length");
  }
  if (config_.actor_every < 1 || config_.target_every < 1) throw Error("drq: actor_every, target_every >= 1");
  p_cols_ = config_.proprio ? stack * config_.proprio_dim : 0;
  repr_dim_ = C * F + p_cols_;
  if (repr_dim_ == 0) throw Error("drq: no cameras and no proprioception: nothing to act on");
  const kn::Precision prec = config_.precision;
  if (prec == kn::Precision::bf16 && !kn::bf16_supported(kn::table())) {
    throw Error(std::string("precision=bf16: the '") + kn::table().name +
                "' kernels this process uses have no bf16 path; use precision=fp32");
  }

  Encoder::Config ec;
  ec.height = config_.height;
  ec.width = config_.width;
  ec.channels = 3 * stack;
  ec.filters = config_.filters;
  ec.layers = config_.encoder_layers;
  ec.precision = prec;
  const size_t img = sz(config_.height) * sz(config_.width) * 3 * sz(stack);
  const int nact = config_.max_act_batch;
  for (int c = 0; c < C; ++c) {
    auto cam = std::make_unique<Camera>();
    cam->index = c;
    cam->enc = std::make_unique<Encoder>(cam->ps, ec);
    cam->critic_trunk = std::make_unique<Trunk>(cam->ps, cam->enc->out_dim(), F, prec);
    cam->ps.finalize();
    cam->enc->init(cam->ps, config_.seed, stream(kInit, c, 0));
    cam->critic_trunk->init(cam->ps, config_.seed, stream(kInit, c, kCriticTrunk));
    // The target: the same layout in its own store, starting as a copy.
    cam->target_enc = std::make_unique<Encoder>(cam->target_ps, ec);
    cam->target_trunk = std::make_unique<Trunk>(cam->target_ps, cam->enc->out_dim(), F, prec);
    cam->target_ps.finalize();
    cam->target_ps.copy_params_from(cam->ps);
    cam->actor_trunk = std::make_unique<Trunk>(actor_ps_, cam->enc->out_dim(), F, prec);
    cam->enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, 2 * B);
    cam->target_enc_acts = std::make_unique<Encoder::Acts>(*cam->target_enc, 2 * B, false);
    cam->act_enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, nact, false);
    cam->critic_acts = std::make_unique<Trunk::Acts>(*cam->critic_trunk, 2 * B);
    cam->actor_acts = std::make_unique<Trunk::Acts>(*cam->actor_trunk, 2 * B);
    cam->target_acts = std::make_unique<Trunk::Acts>(*cam->target_trunk, 2 * B);
    cam->act_actor_acts = std::make_unique<Trunk::Acts>(*cam->actor_trunk, nact);
    cam->obs_u8.resize(2 * sz(B) * img);
    cam->next_u8.resize(2 * sz(B) * img);
    cam->act_u8.resize(sz(nact) * img);
    cam->dt.resize(2 * sz(B) * sz(F));
    cam->denc.resize(2 * sz(B) * sz(cam->enc->out_dim()));
    cams_.push_back(std::move(cam));
  }
  actor_ = std::make_unique<Mlp>(actor_ps_, repr_dim_, H, 2 * A, prec);
  actor_ps_.finalize();
  for (auto& cam : cams_) cam->actor_trunk->init(actor_ps_, config_.seed, stream(kInit, cam->index, kActorTrunk));
  actor_->init(actor_ps_, config_.seed, stream(kInit, kActorModule, 0));
  q1_ = std::make_unique<Mlp>(critic_ps_, repr_dim_ + A, H, 1, prec);
  q2_ = std::make_unique<Mlp>(critic_ps_, repr_dim_ + A, H, 1, prec);
  critic_ps_.finalize();
  q1_->init(critic_ps_, config_.seed, stream(kInit, kQ1Module, 0));
  q2_->init(critic_ps_, config_.seed, stream(kInit, kQ2Module, 0));
  q1_t_ = std::make_unique<Mlp>(critic_target_ps_, repr_dim_ + A, H, 1, prec);
  q2_t_ = std::make_unique<Mlp>(critic_target_ps_, repr_dim_ + A, H, 1, prec);
  critic_target_ps_.finalize();
  critic_target_ps_.copy_params_from(critic_ps_);
  alpha_ps_.reserve(1);
  alpha_ps_.finalize();
  alpha_ps_.params()[0] = std::log(config_.init_temperature);

  batch_ = std::make_unique<Batch>();
  Batch& b = *batch_;
  b.n = B;
  const size_t B1 = sz(B), B2 = 2 * sz(B), R = sz(repr_dim_), Ad = sz(A);
  b.idx.resize(B1);
  b.frames.resize(B1 * sz(stack));
  b.shifts.resize(2 * B1);
  b.p_obs.resize(B1 * sz(stack) * sz(config_.proprio_dim));
  b.p_next.resize(b.p_obs.size());
  b.action.resize(B1 * Ad);
  b.reward.resize(B1);
  b.discount.resize(B1);
  b.eps_target.resize(B2 * Ad);
  b.eps_actor.resize(B1 * Ad);
  b.z.resize(sz(std::max(C, 1)) * B2 * sz(F));
  b.dz.resize(b.z.size());
  b.repr.resize(B2 * R);
  b.x.resize(B2 * (R + Ad));
  b.dx1.resize(b.x.size());
  b.dx2.resize(b.x.size());
  b.drepr.resize(B1 * R);
  b.a.resize(B2 * Ad);
  b.logp.resize(B2);
  b.u.resize(B1 * Ad);
  b.std.resize(B1 * Ad);
  b.draw.resize(B1 * 2 * Ad);
  b.da.resize(B1 * Ad);
  for (auto* v : {&b.q1, &b.q2, &b.qmin, &b.y2, &b.yy, &b.dq1, &b.dq2, &b.dmin}) v->resize(B2);
  b.y.resize(B1);
  b.actor_acts = std::make_unique<Mlp::Acts>(*actor_, 2 * B);
  b.q1_acts = std::make_unique<Mlp::Acts>(*q1_, 2 * B);
  b.q2_acts = std::make_unique<Mlp::Acts>(*q2_, 2 * B);
  b.act_actor_acts = std::make_unique<Mlp::Acts>(*actor_, nact);
  b.act_z.resize(sz(std::max(C, 1)) * sz(nact) * sz(F));
  b.act_repr.resize(sz(nact) * R);
  b.act_eps.resize(sz(nact) * Ad);
  b.act_u.resize(sz(nact) * Ad);
  b.act_shifts.assign(2 * sz(nact), kPad);
}

DrqAgent::~DrqAgent() = default;

uint64_t DrqAgent::stream(Purpose p, int cam, int64_t index) {
  return (uint64_t{p} << 56) | (uint64_t(cam & 0xff) << 48) | (uint64_t(index) & ((1ull << 48) - 1));
}

float DrqAgent::alpha() const { return std::exp(alpha_ps_.params()[0]); }
float DrqAgent::target_entropy() const {
  return config_.target_entropy != 0 ? config_.target_entropy : -static_cast<float>(config_.action_dim);
}

std::vector<ParamStore*> DrqAgent::stores() {
  std::vector<ParamStore*> out;
  for (auto& c : cams_) out.push_back(&c->ps);
  out.push_back(&actor_ps_);
  out.push_back(&critic_ps_);
  for (auto& c : cams_) out.push_back(&c->target_ps);
  out.push_back(&critic_target_ps_);
  out.push_back(&alpha_ps_);
  return out;
}

std::vector<std::string> DrqAgent::store_names() const {
  std::vector<std::string> out;
  for (const auto& cam : config_.cameras) out.push_back("encoder_" + cam);
  out.insert(out.end(), {"actor", "critic"});
  for (const auto& cam : config_.cameras) out.push_back("encoder_" + cam + "_target");
  out.insert(out.end(), {"critic_target", "log_alpha"});
  return out;
}

const Encoder& DrqAgent::encoder(int cam) const { return *cams_.at(sz(cam))->enc; }
const Trunk& DrqAgent::critic_trunk(int cam) const { return *cams_.at(sz(cam))->critic_trunk; }
const Trunk& DrqAgent::actor_trunk(int cam) const { return *cams_.at(sz(cam))->actor_trunk; }

DrqAgent::BatchInputs DrqAgent::batch_inputs() {
  Batch& b = *batch_;
  BatchInputs in{{}, {}, b.p_obs.data(), b.p_next.data(), b.action.data(), b.reward.data(),
                 b.discount.data(), b.eps_target.data(), b.eps_actor.data()};
  for (auto& cam : cams_) {
    in.obs.push_back(cam->obs_u8.data());
    in.next.push_back(cam->next_u8.data());
  }
  return in;
}

// repr (n, R) = [z_0 | ... | p] per row, z (C, n, F); p has n rows, or with repeat_p n / 2 rows
// used twice (the two shifts of one batch share their proprioception).
void DrqAgent::represent(float* repr, const float* z, const float* p, int n, bool repeat_p) const {
  const int F = config_.feature_dim, C = num_cameras();
  const int half = repeat_p ? n / 2 : n;
  for (int part = 0; part < (repeat_p ? 2 : 1); ++part) {
    std::vector<kn::ConcatPart> parts;
    for (int c = 0; c < C; ++c) parts.push_back({z + sz(c) * sz(n) * sz(F) + sz(part) * sz(half) * sz(F), F});
    if (p_cols_ > 0) parts.push_back({p, p_cols_});
    kn::concat_rows(repr + sz(part) * sz(half) * sz(repr_dim_), parts.data(), static_cast<int>(parts.size()), half);
  }
}

// ---- gather -------------------------------------------------------------------------------------

void DrqAgent::gather(const Replay& replay, Rng& rng, int64_t update_index) {
  Batch& b = *batch_;
  const int B = b.n, Fs = config_.frame_stack, P = config_.proprio_dim, A = config_.action_dim;
  const size_t img = sz(config_.height) * sz(config_.width) * 3 * sz(Fs);
  replay.sample(rng, B, b.idx.data());
  for (auto& cam : cams_) {
    for (int which = 0; which < 2; ++which) {
      for (int i = 0; i < B; ++i) {
        const int64_t seq = which == 0 ? b.idx[sz(i)].seq : replay.next_seq(b.idx[sz(i)].env, b.idx[sz(i)].seq);
        for (int f = 0; f < Fs; ++f) {
          b.frames[sz(i) * sz(Fs) + sz(f)] = replay.stack_frame(b.idx[sz(i)].env, seq, cam->index, f);
        }
      }
      uint8_t* dst = which == 0 ? cam->obs_u8.data() : cam->next_u8.data();
      for (int k = 0; k < 2; ++k) {
        const Purpose p = which == 0 ? (k == 0 ? kAugObs1 : kAugObs2) : (k == 0 ? kAugNext1 : kAugNext2);
        if (config_.augment) {
          kn::draw_shifts(b.shifts.data(), B, kPad, config_.seed, stream(p, cam->index, update_index), 0);
        } else {
          std::fill(b.shifts.begin(), b.shifts.end(), kPad);  // the centre crop: the frame itself
        }
        kn::random_shift_u8(dst + sz(k) * sz(B) * img, b.frames.data(), b.shifts.data(), B, Fs,
                            config_.height, config_.width, kPad);
      }
    }
  }
  for (int i = 0; i < B; ++i) {
    const auto [env, seq] = b.idx[sz(i)];
    const int64_t next = replay.next_seq(env, seq);
    for (int f = 0; f < Fs; ++f) {
      std::memcpy(&b.p_obs[(sz(i) * sz(Fs) + sz(f)) * sz(P)], replay.stack_proprio(env, seq, f), sizeof(float) * sz(P));
      std::memcpy(&b.p_next[(sz(i) * sz(Fs) + sz(f)) * sz(P)], replay.stack_proprio(env, next, f), sizeof(float) * sz(P));
    }
    std::memcpy(&b.action[sz(i) * sz(A)], replay.action(env, seq), sizeof(float) * sz(A));
    b.reward[sz(i)] = replay.nstep_reward(env, seq);
    const bool last = config_.timeout_terminal && next - replay.episode_first(env, next) >= config_.episode_steps;
    b.discount[sz(i)] = last ? 0.f : replay.discount(env, seq);  // 0 at a terminal (success)
  }
  kn::normal_fill(b.eps_target.data(), b.eps_target.size(), config_.seed, stream(kTargetNoise, 0, update_index), 0);
  kn::normal_fill(b.eps_actor.data(), b.eps_actor.size(), config_.seed, stream(kActorNoise, 0, update_index), 0);
}

LearnerMetrics DrqAgent::update(const Replay& replay, Rng& rng, int64_t, int64_t update_index) {
  gather(replay, rng, update_index);
  const DrqMetrics m = update_from_batch(update_index);
  LearnerMetrics out;
  out.critic_loss = m.critic_loss;
  out.actor_loss = m.actor_loss;
  out.q_mean = m.q_mean;
  out.alpha = m.alpha;
  out.entropy = m.entropy;
  out.actor_step = m.actor_step;
  return out;
}

DrqMetrics DrqAgent::update_from_batch(int64_t update_index) {
  DrqMetrics m;
  critic_target(m);
  critic_loss_backward(m);
  critic_step();
  // As DrQ's `step % actor_update_frequency == 0` with the update count for the step.
  if (update_index % config_.actor_every == 0) {
    actor_loss_backward(m);
    alpha_loss_backward(m);
    actor_alpha_step();
    m.actor_step = true;
  }
  if (update_index % config_.target_every == 0) {
    soft_update();
    m.target_step = true;
  }
  m.alpha = alpha();
  return m;
}

// ---- critic -------------------------------------------------------------------------------------

void DrqAgent::critic_target(DrqMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, B2 = 2 * B, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  const float alpha_now = alpha();
  // a' ~ pi(z') on both next-obs shifts (the online encoder and actor trunk, no gradient).
  for (auto& cam : cams_) {
    const float* f = cam->enc->forward(cam->ps, *cam->enc_acts, cam->next_u8.data(), B2);
    const float* z = cam->actor_trunk->forward(actor_ps_, *cam->actor_acts, f, B2);
    std::memcpy(b.z.data() + sz(cam->index) * sz(B2) * sz(F), z, sizeof(float) * sz(B2) * sz(F));
  }
  represent(b.repr.data(), b.z.data(), b.p_next.data(), B2, true);
  const float* raw = actor_->forward(actor_ps_, *b.actor_acts, b.repr.data(), B2);
  config_.policy.forward(b.a.data(), b.logp.data(), nullptr, nullptr, raw, b.eps_target.data(), B2, A);
  // min Q'(z'_target, a') with the target encoder, trunk and heads.
  for (auto& cam : cams_) {
    const float* f = cam->target_enc->forward(cam->target_ps, *cam->target_enc_acts, cam->next_u8.data(), B2);
    const float* z = cam->target_trunk->forward(cam->target_ps, *cam->target_acts, f, B2);
    std::memcpy(b.z.data() + sz(cam->index) * sz(B2) * sz(F), z, sizeof(float) * sz(B2) * sz(F));
  }
  represent(b.repr.data(), b.z.data(), b.p_next.data(), B2, true);
  {
    const kn::ConcatPart parts[2] = {{b.repr.data(), R}, {b.a.data(), A}};
    kn::concat_rows(b.x.data(), parts, 2, B2);
  }
  std::memcpy(b.q1.data(), q1_t_->forward(critic_target_ps_, *b.q1_acts, b.x.data(), B2), sizeof(float) * sz(B2));
  std::memcpy(b.q2.data(), q2_t_->forward(critic_target_ps_, *b.q2_acts, b.x.data(), B2), sizeof(float) * sz(B2));
  kn::min_forward(b.qmin.data(), b.q1.data(), b.q2.data(), sz(B2));
  for (int i = 0; i < B2; ++i) {
    const float v = b.qmin[sz(i)] - alpha_now * b.logp[sz(i)];
    b.y2[sz(i)] = b.reward[sz(i % B)] + b.discount[sz(i % B)] * v;
  }
  double sum = 0;
  for (int i = 0; i < B; ++i) {
    b.y[sz(i)] = (b.y2[sz(i)] + b.y2[sz(i + B)]) / 2.f;
    sum += b.y[sz(i)];
  }
  m.target_mean = sum / B;
}

double DrqAgent::critic_loss_backward(DrqMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, B2 = 2 * B, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  const int C = num_cameras();
  // Both obs shifts as one batch of 2B rows: each shift's MSE is a mean over B, so the sum of the
  // two is twice the mean over 2B.
  for (auto& cam : cams_) {
    const float* f = cam->enc->forward(cam->ps, *cam->enc_acts, cam->obs_u8.data(), B2);
    const float* z = cam->critic_trunk->forward(cam->ps, *cam->critic_acts, f, B2);
    std::memcpy(b.z.data() + sz(cam->index) * sz(B2) * sz(F), z, sizeof(float) * sz(B2) * sz(F));
  }
  represent(b.repr.data(), b.z.data(), b.p_obs.data(), B2, true);
  for (int k = 0; k < 2; ++k) {
    const kn::ConcatPart parts[2] = {{b.repr.data() + sz(k) * sz(B) * sz(R), R}, {b.action.data(), A}};
    kn::concat_rows(b.x.data() + sz(k) * sz(B) * sz(R + A), parts, 2, B);
  }
  std::memcpy(b.q1.data(), q1_->forward(critic_ps_, *b.q1_acts, b.x.data(), B2), sizeof(float) * sz(B2));
  std::memcpy(b.q2.data(), q2_->forward(critic_ps_, *b.q2_acts, b.x.data(), B2), sizeof(float) * sz(B2));
  for (int i = 0; i < B2; ++i) b.yy[sz(i)] = b.y[sz(i % B)];
  std::fill(b.dq1.begin(), b.dq1.end(), 0.f);
  std::fill(b.dq2.begin(), b.dq2.end(), 0.f);
  m.critic_loss = 2.0 * (kn::mse_loss(b.dq1.data(), b.q1.data(), b.yy.data(), sz(B2), 2.f) +
                         kn::mse_loss(b.dq2.data(), b.q2.data(), b.yy.data(), sz(B2), 2.f));
  double q_sum = 0;
  for (int i = 0; i < B; ++i) q_sum += 0.5 * (b.q1[sz(i)] + b.q2[sz(i)]);
  m.q_mean = q_sum / B;

  critic_ps_.zero_grad();
  for (auto& cam : cams_) cam->ps.zero_grad();
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  q2_->backward(critic_ps_, *b.q2_acts, b.dq2.data(), b.dx2.data());
  if (C > 0) {
    for (size_t i = 0; i < b.dx1.size(); ++i) b.dx1[i] += b.dx2[i];
    std::vector<kn::ConcatGrad> parts;
    for (int c = 0; c < C; ++c) parts.push_back({b.dz.data() + sz(c) * sz(B2) * sz(F), F});
    if (p_cols_ > 0) parts.push_back({nullptr, p_cols_});
    parts.push_back({nullptr, A});
    kn::concat_rows_backward(parts.data(), static_cast<int>(parts.size()), b.dx1.data(), B2);
    for (auto& cam : cams_) {
      cam->critic_trunk->backward(cam->ps, *cam->critic_acts, b.dz.data() + sz(cam->index) * sz(B2) * sz(F),
                                  cam->denc.data());
      cam->enc->backward(cam->ps, *cam->enc_acts, cam->denc.data());
    }
  }
  return m.critic_loss;
}

void DrqAgent::critic_step() {
  const kn::AdamConfig adam{config_.lr, 0.9, 0.999, 1e-8};
  critic_ps_.adam_step(adam);
  for (auto& cam : cams_) cam->ps.adam_step(adam);
}

// ---- actor and temperature ----------------------------------------------------------------------

double DrqAgent::actor_loss_backward(DrqMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  const int C = num_cameras();
  const float alpha_now = alpha();
  // Conv features of the first obs shift from the (updated) shared encoder, detached: the actor
  // trunk and the critic trunk both read them. z: actor features at [0, B), critic's at [B, 2B).
  for (auto& cam : cams_) {
    const float* f = cam->enc->forward(cam->ps, *cam->enc_acts, cam->obs_u8.data(), B);
    const float* za = cam->actor_trunk->forward(actor_ps_, *cam->actor_acts, f, B);
    const float* zc = cam->critic_trunk->forward(cam->ps, *cam->critic_acts, f, B);
    float* z = b.z.data() + sz(cam->index) * 2 * sz(B) * sz(F);
    std::memcpy(z, za, sizeof(float) * sz(B) * sz(F));
    std::memcpy(z + sz(B) * sz(F), zc, sizeof(float) * sz(B) * sz(F));
  }
  // Actor repr rows [0, B), critic repr rows [B, 2B) (represent over 2B with p repeated).
  represent(b.repr.data(), b.z.data(), b.p_obs.data(), 2 * B, true);
  const float* raw = actor_->forward(actor_ps_, *b.actor_acts, b.repr.data(), B);
  config_.policy.forward(b.a.data(), b.logp.data(), b.u.data(), b.std.data(), raw, b.eps_actor.data(), B, A);
  {
    const kn::ConcatPart parts[2] = {{b.repr.data() + sz(B) * sz(R), R}, {b.a.data(), A}};
    kn::concat_rows(b.x.data(), parts, 2, B);
  }
  std::memcpy(b.q1.data(), q1_->forward(critic_ps_, *b.q1_acts, b.x.data(), B), sizeof(float) * sz(B));
  std::memcpy(b.q2.data(), q2_->forward(critic_ps_, *b.q2_acts, b.x.data(), B), sizeof(float) * sz(B));
  kn::min_forward(b.qmin.data(), b.q1.data(), b.q2.data(), sz(B));
  double loss = 0, logp_sum = 0;
  for (int i = 0; i < B; ++i) {
    loss += double(alpha_now) * b.logp[sz(i)] - b.qmin[sz(i)];
    logp_sum += b.logp[sz(i)];
  }
  m.actor_loss = loss / B;
  m.entropy = -logp_sum / B;
  // d/da through min(Q1, Q2) (the critic's own gradients land in its store and are zeroed before
  // its next step), then through the squashed Gaussian with d/d log pi = alpha / B.
  std::fill(b.dmin.begin(), b.dmin.begin() + B, -1.f / static_cast<float>(B));
  std::fill(b.dq1.begin(), b.dq1.begin() + B, 0.f);
  std::fill(b.dq2.begin(), b.dq2.begin() + B, 0.f);
  kn::min_backward(b.dq1.data(), b.dq2.data(), b.dmin.data(), b.q1.data(), b.q2.data(), sz(B));
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  q2_->backward(critic_ps_, *b.q2_acts, b.dq2.data(), b.dx2.data());
  for (int i = 0; i < B; ++i) {
    for (int j = 0; j < A; ++j) {
      const size_t at = sz(i) * sz(R + A) + sz(R) + sz(j);
      b.da[sz(i) * sz(A) + sz(j)] = b.dx1[at] + b.dx2[at];
    }
  }
  std::vector<float>& dlogp = b.dmin;  // reused: (B) = alpha / B
  std::fill(dlogp.begin(), dlogp.begin() + B, alpha_now / static_cast<float>(B));
  config_.policy.backward(b.draw.data(), b.da.data(), dlogp.data(), raw, b.eps_actor.data(), b.a.data(),
                          b.std.data(), B, A);
  actor_ps_.zero_grad();
  actor_->backward(actor_ps_, *b.actor_acts, b.draw.data(), C > 0 ? b.drepr.data() : nullptr);
  if (C > 0) {
    std::vector<kn::ConcatGrad> parts;
    for (int c = 0; c < C; ++c) parts.push_back({b.dz.data() + sz(c) * sz(B) * sz(F), F});
    if (p_cols_ > 0) parts.push_back({nullptr, p_cols_});
    kn::concat_rows_backward(parts.data(), static_cast<int>(parts.size()), b.drepr.data(), B);
    // The conv features are detached: the trunk's input gradient is not needed.
    for (auto& cam : cams_) {
      cam->actor_trunk->backward(actor_ps_, *cam->actor_acts, b.dz.data() + sz(cam->index) * sz(B) * sz(F), nullptr);
    }
  }
  return m.actor_loss;
}

double DrqAgent::alpha_loss_backward(DrqMetrics& m) {
  const Batch& b = *batch_;
  const int B = b.n;
  const float alpha_now = alpha(), h = target_entropy();
  // d/d log_alpha of mean(exp(log_alpha) (-log pi - target_entropy)), log pi detached.
  double s = 0;
  for (int i = 0; i < B; ++i) s += double(-b.logp[sz(i)] - h);
  const double mean = s / B;
  m.alpha_loss = alpha_now * mean;
  alpha_ps_.zero_grad();
  alpha_ps_.grads()[0] = static_cast<float>(alpha_now * mean);
  return m.alpha_loss;
}

void DrqAgent::actor_alpha_step() {
  const kn::AdamConfig adam{config_.lr, 0.9, 0.999, 1e-8};
  actor_ps_.adam_step(adam);
  alpha_ps_.adam_step(adam);
}

void DrqAgent::soft_update() {
  for (auto& cam : cams_) cam->target_ps.soft_update_from(cam->ps, config_.tau);
  critic_target_ps_.soft_update_from(critic_ps_, config_.tau);
}

// ---- acting -------------------------------------------------------------------------------------

void DrqAgent::act(float* actions, const uint8_t* const* frames, const float* proprio, int n, int64_t,
                   bool eval, uint64_t counter) {
  if (n < 1 || n > config_.max_act_batch) {
    throw Error("drq: act() for " + std::to_string(n) + " envs, built for at most " +
                std::to_string(config_.max_act_batch));
  }
  Batch& b = *batch_;
  const int C = num_cameras(), F = config_.feature_dim, Fs = config_.frame_stack, A = config_.action_dim;
  std::vector<const uint8_t*> ptrs(sz(n) * sz(Fs));
  for (auto& cam : cams_) {
    for (int e = 0; e < n; ++e) {
      for (int f = 0; f < Fs; ++f) ptrs[sz(e) * sz(Fs) + sz(f)] = frames[(sz(e) * sz(C) + sz(cam->index)) * sz(Fs) + sz(f)];
    }
    kn::random_shift_u8(cam->act_u8.data(), ptrs.data(), b.act_shifts.data(), n, Fs, config_.height,
                        config_.width, kPad);
    const float* f = cam->enc->forward(cam->ps, *cam->act_enc_acts, cam->act_u8.data(), n);
    const float* z = cam->actor_trunk->forward(actor_ps_, *cam->act_actor_acts, f, n);
    std::memcpy(b.act_z.data() + sz(cam->index) * sz(n) * sz(F), z, sizeof(float) * sz(n) * sz(F));
  }
  represent(b.act_repr.data(), b.act_z.data(), proprio, n, false);
  const float* raw = actor_->forward(actor_ps_, *b.act_actor_acts, b.act_repr.data(), n);
  if (eval) {
    SquashedGaussian::mean_action(actions, raw, n, A);
  } else {
    kn::normal_fill(b.act_eps.data(), sz(n) * sz(A), config_.seed, stream(kActNoise, 0, static_cast<int64_t>(counter)), 0);
    config_.policy.forward(actions, nullptr, nullptr, nullptr, raw, b.act_eps.data(), n, A);
  }
}

double DrqAgent::update_flops() const {
  const double B = config_.batch;
  const double actor_share = 1.0 / config_.actor_every;
  double f = 0;
  for (const auto& cam : cams_) {
    const auto& convs = cam->enc->convs();
    for (size_t l = 0; l < convs.size(); ++l) {
      const auto& d = convs[l].dims;
      const double fwd = 2.0 * 9 * d.cin * d.cout * d.oh * d.ow;  // per sample
      // forwards: next obs online + target (2 x 2B), obs (2B), actor step (B); backward on 2B:
      // weight gradient, input gradient (not for the first layer)
      f += fwd * (6 * B + actor_share * B + 2 * B * (l == 0 ? 1 : 2));
    }
    const double t = 2.0 * cam->critic_trunk->in_dim() * cam->critic_trunk->width();
    // forwards: actor + target trunk on 2B next obs, critic on 2B obs; its backward (dW, dX) on
    // 2B; actor step: actor and critic trunks forward on B, actor trunk dW on B.
    f += t * (6 * B + 4 * B + actor_share * 3 * B);
  }
  const double H = config_.hidden, R = repr_dim_, A = config_.action_dim;
  const double actor = 2.0 * (R * H + H * H + H * 2 * A);
  const double head = 2.0 * ((R + A) * H + H * H + H);
  // actor MLP: forward on 2B (targets), forward + backward (dW, dX) on B (actor step);
  // each head: target forward 2B, critic forward + backward 2B, actor step forward + backward B.
  f += actor * (2 * B + actor_share * 3 * B) + 2 * head * (2 * B + 3 * 2 * B + actor_share * 3 * B);
  return f;
}

}  // namespace hands::learn
