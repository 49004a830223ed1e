#include "learn/agents/dac.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "core/error.hpp"

namespace hands::learn {

namespace kn = hands::kernels;

namespace {

size_t sz(int64_t v) { return static_cast<size_t>(v); }

double softplus(double x) { return std::max(x, 0.0) + std::log1p(std::exp(-std::abs(x))); }
double sigmoid(double x) { return x >= 0 ? 1.0 / (1.0 + std::exp(-x)) : std::exp(x) / (1.0 + std::exp(x)); }

// t (cols, rows) = w (rows, cols)^T.
void transpose(float* t, const float* w, int rows, int cols) {
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) t[sz(c) * sz(rows) + sz(r)] = w[sz(r) * sz(cols) + sz(c)];
  }
}

}  // namespace

// ---- presets ------------------------------------------------------------------------------------

std::vector<std::string> dac_preset_names() { return {"h", "3", "h+3"}; }

DacConfig dac_preset(const std::string& name) {
  DacConfig c;
  c.name = name;
  if (name == "h") {
    c.cameras = {"h"};
  } else if (name == "3") {
    c.cameras = {"3"};
  } else if (name == "h+3") {
    c.cameras = {"h", "3"};
  } else {
    std::string all;
    for (const auto& n : dac_preset_names()) all += (all.empty() ? "" : ", ") + n;
    throw ArgError("agent", "unknown agent '" + name + "' for learner=dac (known: " + all +
                                "; images only, no proprioception, as the paper's DAC)");
  }
  return c;
}

// ---- the discriminator's objective --------------------------------------------------------------

double gradient_penalty(const Mlp& mlp, ParamStore& ps, Mlp::Acts& acts, const float* x, int n,
                        float lambda, double* grad_norm_mean) {
  const kn::Table& k = kn::table();
  const int in = mlp.in_dim(), H = mlp.layer(0).out;
  if (mlp.out_dim() != 1 || mlp.layer(1).out != H) throw Error("gradient_penalty: needs an MLP in -> H -> H -> 1");
  mlp.forward(ps, acts, x, n, k);  // the ReLU masks (the products below are fp32)
  const float* W1 = ps.param(mlp.layer(0).w);  // (H, in)
  const float* W2 = ps.param(mlp.layer(1).w);  // (H, H)
  const float* w3 = ps.param(mlp.layer(2).w);  // (1, H)
  const size_t nh = sz(n) * sz(H), ni = sz(n) * sz(in);
  std::vector<float> W1t(sz(in) * sz(H)), W2t(sz(H) * sz(H)), d2(nh), d1(nh), g(ni), v(ni), p1(nh), p2(nh),
      ones(sz(n), 1.f), db(sz(H));
  transpose(W1t.data(), W1, H, in);
  transpose(W2t.data(), W2, H, H);
  const float* h1 = acts.h1.data();
  const float* h2 = acts.h2.data();
  // d2 = m2 . w3 (the gradient of h at layer 2's pre-activation), d1 = m1 . (d2 W2), g = d1 W1.
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < H; ++j) d2[sz(i) * sz(H) + sz(j)] = h2[sz(i) * sz(H) + sz(j)] > 0.f ? w3[j] : 0.f;
  }
  kn::linear_forward(d1.data(), d2.data(), W2t.data(), nullptr, n, H, H, k);
  for (size_t i = 0; i < nh; ++i) d1[i] = h1[i] > 0.f ? d1[i] : 0.f;
  kn::linear_forward(g.data(), d1.data(), W1t.data(), nullptr, n, H, in, k);
  // P = lambda / n sum (|g| - 1)^2; v = dP/dg.
  double penalty = 0, norms = 0;
  for (int i = 0; i < n; ++i) {
    double s = 0;
    for (int c = 0; c < in; ++c) s += double(g[sz(i) * sz(in) + sz(c)]) * g[sz(i) * sz(in) + sz(c)];
    const double norm = std::sqrt(s);
    norms += norm;
    penalty += (norm - 1.0) * (norm - 1.0);
    const double scale = norm > 1e-12 ? double(lambda) / n * 2.0 * (norm - 1.0) / norm : 0.0;
    for (int c = 0; c < in; ++c) v[sz(i) * sz(in) + sz(c)] = static_cast<float>(scale * g[sz(i) * sz(in) + sz(c)]);
  }
  // The directional derivative along v: p1 = m1 . (v W1^T), p2 = m2 . (p1 W2^T); then
  // dW1 += d1^T v, dW2 += d2^T p1, dw3 += sum_i p2_i (masks are constant in the weights a.e.).
  kn::linear_forward(p1.data(), v.data(), W1, nullptr, n, in, H, k);
  for (size_t i = 0; i < nh; ++i) p1[i] = h1[i] > 0.f ? p1[i] : 0.f;
  kn::linear_forward(p2.data(), p1.data(), W2, nullptr, n, H, H, k);
  for (size_t i = 0; i < nh; ++i) p2[i] = h2[i] > 0.f ? p2[i] : 0.f;
  kn::linear_backward(nullptr, ps.grad(mlp.layer(0).w), db.data(), d1.data(), v.data(), W1, n, in, H, k);
  kn::linear_backward(nullptr, ps.grad(mlp.layer(1).w), db.data(), d2.data(), p1.data(), W2, n, H, H, k);
  kn::linear_backward(nullptr, ps.grad(mlp.layer(2).w), db.data(), ones.data(), p2.data(), w3, n, H, 1, k);
  if (grad_norm_mean) *grad_norm_mean = norms / n;
  return double(lambda) * penalty / n;
}

DiscLoss discriminator_loss_backward(const Mlp& mlp, ParamStore& ps, Mlp::Acts& acts, Mlp::Acts& gp_acts,
                                     const float* x_e, const float* x_p, const float* x_mix, int n,
                                     float lambda, std::vector<float>& scratch) {
  const int in = mlp.in_dim();
  scratch.resize(2 * sz(n) * sz(in) + 2 * sz(n));
  float* X = scratch.data();
  float* dy = X + 2 * sz(n) * sz(in);
  std::memcpy(X, x_e, sizeof(float) * sz(n) * sz(in));
  std::memcpy(X + sz(n) * sz(in), x_p, sizeof(float) * sz(n) * sz(in));
  const float* h = mlp.forward(ps, acts, X, 2 * n);
  DiscLoss out;
  double bce = 0, de = 0, dp = 0;
  for (int i = 0; i < n; ++i) {
    const double he = h[i], hp = h[n + i];
    bce += softplus(-he) + softplus(hp);
    de += sigmoid(he);
    dp += sigmoid(hp);
    dy[i] = static_cast<float>(-sigmoid(-he) / n);
    dy[n + i] = static_cast<float>(sigmoid(hp) / n);
  }
  mlp.backward(ps, acts, dy, nullptr);
  out.bce = bce / n;
  out.expert_d = de / n;
  out.policy_d = dp / n;
  if (lambda > 0) out.penalty = gradient_penalty(mlp, ps, gp_acts, x_mix, n, lambda, &out.grad_norm);
  out.loss = out.bce + out.penalty;
  return out;
}

// ---- state --------------------------------------------------------------------------------------

// One camera: the shared encoder + trunk (the critic's optimiser), its target copy, activations
// and the augmented stacks of obs, next obs and expert obs.
struct DacAgent::Camera {
  int index = 0;
  ParamStore ps, target_ps;
  std::unique_ptr<Encoder> enc, target_enc;
  std::unique_ptr<Trunk> trunk, target_trunk;
  std::unique_ptr<Encoder::Acts> enc_acts, exp_enc_acts, target_enc_acts, act_enc_acts;
  std::unique_ptr<Trunk::Acts> trunk_acts, exp_trunk_acts, target_trunk_acts, act_trunk_acts;
  std::vector<uint8_t> obs_u8, next_u8, exp_u8, act_u8;  // (B, H, W, 3F) x 3, (n, H, W, 3F)
  std::vector<float> denc;                               // (B, encoder out)
};

struct DacAgent::Batch {
  int n = 0;
  std::vector<const uint8_t*> frames;                   // (C, 3 kinds, B, F) as gathered
  std::vector<int> shifts;                              // (C, 3 kinds, B, 2)
  std::vector<ReplaySample> idx;                        // (B)
  std::vector<float> obs_abs, next_abs, exp_abs;        // (B) absorbing flags
  std::vector<float> discount;                          // (B) of the critic target
  std::vector<float> action, exp_action;                // (B, A)
  std::vector<float> eps_target, mix;                   // (B, A), (B)
  std::vector<float> zp, ze, zn, dz;                    // (C, B, F)
  std::vector<float> repr_p, repr_e, repr_n, drepr;     // (B, R)
  std::vector<float> x_p, x_e, x_mix, x_n, dx1, dx2;    // (B, R + A)
  std::vector<float> reward, y, q1, q2, qmin, dq1, dq2;  // (B)
  std::vector<float> a, da, dpre;                       // (B, A)
  std::vector<float> disc_scratch;
  std::unique_ptr<Mlp::Acts> disc_acts, gp_acts, q1_acts, q2_acts, actor_acts, act_actor_acts;
  std::vector<float> act_z, act_repr, act_eps;          // acting: (C, n, F), (n, R), (n, A)
  std::vector<int> act_shifts;                          // (n, 2) all = pad: the frame itself
};

DacAgent::DacAgent(const DacConfig& config, const Demos& demos) : config_(config), demos_(demos) {
  const int F = config_.feature_dim, B = config_.batch, C = num_cameras();
  const int stack = config_.frame_stack, A = config_.action_dim;
  if (C < 1) throw Error("dac: no cameras (DAC acts on images only)");
  if (C >= kActorModule || config_.encoder_layers >= kTrunk) throw Error("dac: too many cameras or encoder layers");
  if (config_.actor_every < 1 || config_.target_every < 1) throw Error("dac: actor_every, target_every >= 1");
  for (const std::string& cam : config_.cameras) {
    const int i = demos_.camera_index(cam);
    if (i < 0) throw ArgError("demos", "the demonstrations have no camera '" + cam + "'");
    demo_cams_.push_back(i);
  }
  if (demos_.frame_stack != stack || demos_.height != config_.height || demos_.width != config_.width ||
      demos_.action_dim != A) {
    throw ArgError("demos", "the demonstrations' image size, frame stack or action dim differ from the agent's");
  }
  for (int e = 0; e < demos_.episodes(); ++e) {
    for (int t = 0; t < demos_.lengths[sz(e)]; ++t) demo_index_.emplace_back(e, t);
    if (demos_.terminal[sz(e)]) demo_terminal_eps_.push_back(e);
  }
  if (demo_index_.empty()) throw ArgError("demos", "the demonstrations hold no transitions");
  repr_dim_ = C * F + (config_.absorbing ? 1 : 0);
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
    cam->trunk = std::make_unique<Trunk>(cam->ps, cam->enc->out_dim(), F, prec);
    cam->ps.finalize();
    cam->enc->init(cam->ps, config_.seed, stream(kInit, c, 0));
    cam->trunk->init(cam->ps, config_.seed, stream(kInit, c, kTrunk));
    cam->target_enc = std::make_unique<Encoder>(cam->target_ps, ec);
    cam->target_trunk = std::make_unique<Trunk>(cam->target_ps, cam->enc->out_dim(), F, prec);
    cam->target_ps.finalize();
    cam->target_ps.copy_params_from(cam->ps);
    cam->enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, B);
    cam->exp_enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, B, false);
    cam->target_enc_acts = std::make_unique<Encoder::Acts>(*cam->target_enc, B, false);
    cam->act_enc_acts = std::make_unique<Encoder::Acts>(*cam->enc, nact, false);
    cam->trunk_acts = std::make_unique<Trunk::Acts>(*cam->trunk, B);
    cam->exp_trunk_acts = std::make_unique<Trunk::Acts>(*cam->trunk, B);
    cam->target_trunk_acts = std::make_unique<Trunk::Acts>(*cam->target_trunk, B);
    cam->act_trunk_acts = std::make_unique<Trunk::Acts>(*cam->trunk, nact);
    cam->obs_u8.resize(sz(B) * img);
    cam->next_u8.resize(sz(B) * img);
    cam->exp_u8.resize(sz(B) * img);
    cam->act_u8.resize(sz(nact) * img);
    cam->denc.resize(sz(B) * sz(cam->enc->out_dim()));
    cams_.push_back(std::move(cam));
  }
  const int R = repr_dim_;
  actor_ = std::make_unique<Mlp>(actor_ps_, R, config_.actor_hidden, A, prec);
  actor_ps_.finalize();
  actor_->init(actor_ps_, config_.seed, stream(kInit, kActorModule, 0));
  actor_t_ = std::make_unique<Mlp>(actor_target_ps_, R, config_.actor_hidden, A, prec);
  actor_target_ps_.finalize();
  actor_target_ps_.copy_params_from(actor_ps_);
  q1_ = std::make_unique<Mlp>(critic_ps_, R + A, config_.critic_hidden, 1, prec);
  q2_ = std::make_unique<Mlp>(critic_ps_, R + A, config_.critic_hidden, 1, prec);
  critic_ps_.finalize();
  q1_->init(critic_ps_, config_.seed, stream(kInit, kQ1Module, 0));
  q2_->init(critic_ps_, config_.seed, stream(kInit, kQ2Module, 0));
  q1_t_ = std::make_unique<Mlp>(critic_target_ps_, R + A, config_.critic_hidden, 1, prec);
  q2_t_ = std::make_unique<Mlp>(critic_target_ps_, R + A, config_.critic_hidden, 1, prec);
  critic_target_ps_.finalize();
  critic_target_ps_.copy_params_from(critic_ps_);
  disc_ = std::make_unique<Mlp>(disc_ps_, R + A, config_.disc_hidden, 1, prec);
  disc_ps_.finalize();
  disc_->init(disc_ps_, config_.seed, stream(kInit, kDiscModule, 0));

  batch_ = std::make_unique<Batch>();
  Batch& b = *batch_;
  b.n = B;
  const size_t B1 = sz(B), Rs = sz(R), Ad = sz(A), X = Rs + Ad, Z = sz(C) * B1 * sz(F);
  b.frames.resize(sz(C) * 3 * B1 * sz(stack));
  b.shifts.resize(sz(C) * 3 * 2 * B1);
  b.idx.resize(B1);
  for (auto* v : {&b.obs_abs, &b.next_abs, &b.exp_abs, &b.discount, &b.mix, &b.reward, &b.y, &b.q1, &b.q2, &b.qmin, &b.dq1, &b.dq2}) {
    v->resize(B1);
  }
  for (auto* v : {&b.action, &b.exp_action, &b.eps_target, &b.a, &b.da, &b.dpre}) v->resize(B1 * Ad);
  for (auto* v : {&b.zp, &b.ze, &b.zn, &b.dz}) v->resize(Z);
  for (auto* v : {&b.repr_p, &b.repr_e, &b.repr_n, &b.drepr}) v->resize(B1 * Rs);
  for (auto* v : {&b.x_p, &b.x_e, &b.x_mix, &b.x_n, &b.dx1, &b.dx2}) v->resize(B1 * X);
  b.disc_acts = std::make_unique<Mlp::Acts>(*disc_, 2 * B);
  b.gp_acts = std::make_unique<Mlp::Acts>(*disc_, B);
  b.q1_acts = std::make_unique<Mlp::Acts>(*q1_, B);
  b.q2_acts = std::make_unique<Mlp::Acts>(*q2_, B);
  b.actor_acts = std::make_unique<Mlp::Acts>(*actor_, B);
  b.act_actor_acts = std::make_unique<Mlp::Acts>(*actor_, nact);
  b.act_z.resize(sz(C) * sz(nact) * sz(F));
  b.act_repr.resize(sz(nact) * Rs);
  b.act_eps.resize(sz(nact) * Ad);
  b.act_shifts.assign(2 * sz(nact), kPad);
}

DacAgent::~DacAgent() = default;

uint64_t DacAgent::stream(Purpose p, int cam, int64_t index) {
  return (uint64_t{p} << 56) | (uint64_t(cam & 0xff) << 48) | (uint64_t(index) & ((1ull << 48) - 1));
}

std::vector<ParamStore*> DacAgent::stores() {
  std::vector<ParamStore*> out;
  for (auto& c : cams_) out.push_back(&c->ps);
  out.push_back(&actor_ps_);
  out.push_back(&critic_ps_);
  out.push_back(&disc_ps_);
  for (auto& c : cams_) out.push_back(&c->target_ps);
  out.push_back(&critic_target_ps_);
  out.push_back(&actor_target_ps_);
  return out;
}

DacAgent::BatchInputs DacAgent::batch_inputs() {
  Batch& b = *batch_;
  BatchInputs in{};
  const size_t B = sz(b.n), Fs = sz(config_.frame_stack);
  for (auto& cam : cams_) {
    std::array<uint8_t*, 3> images = {cam->obs_u8.data(), cam->next_u8.data(), cam->exp_u8.data()};
    std::array<const uint8_t* const*, 3> frames{};
    std::array<int*, 3> shifts{};
    for (size_t k = 0; k < 3; ++k) {
      const size_t at = sz(cam->index) * 3 + k;
      frames[k] = b.frames.data() + at * B * Fs;
      shifts[k] = b.shifts.data() + at * B * 2;
    }
    in.images.push_back(images);
    in.frames.push_back(frames);
    in.shifts.push_back(shifts);
  }
  in.obs_abs = b.obs_abs.data();
  in.next_abs = b.next_abs.data();
  in.exp_abs = b.exp_abs.data();
  in.action = b.action.data();
  in.exp_action = b.exp_action.data();
  in.discount = b.discount.data();
  in.eps_target = b.eps_target.data();
  in.mix = b.mix.data();
  return in;
}

const Encoder& DacAgent::encoder(int cam) const { return *cams_.at(sz(cam))->enc; }
const Trunk& DacAgent::trunk(int cam) const { return *cams_.at(sz(cam))->trunk; }

std::vector<std::string> DacAgent::store_names() const {
  std::vector<std::string> out;
  for (const auto& cam : config_.cameras) out.push_back("encoder_" + cam);
  out.insert(out.end(), {"actor", "critic", "discriminator"});
  for (const auto& cam : config_.cameras) out.push_back("encoder_" + cam + "_target");
  out.insert(out.end(), {"critic_target", "actor_target"});
  return out;
}

// repr (n, R) = [z_0 (1 - flag) | ... | flag] per row, z (C, n, F); flag (n) (or null: 0).
void DacAgent::represent(float* repr, const float* z, const float* flag, int n) const {
  const int F = config_.feature_dim, C = num_cameras(), R = repr_dim_;
  for (int i = 0; i < n; ++i) {
    const float f = flag ? flag[i] : 0.f;
    float* row = repr + sz(i) * sz(R);
    for (int c = 0; c < C; ++c) {
      const float* zi = z + (sz(c) * sz(n) + sz(i)) * sz(F);
      for (int j = 0; j < F; ++j) row[sz(c) * sz(F) + sz(j)] = f > 0.f ? 0.f : zi[j];
    }
    if (config_.absorbing) row[R - 1] = f;
  }
}

bool DacAgent::terminal_transition(const Replay& replay, int env, int64_t seq) const {
  return replay.terminal(env, replay.next_seq(env, seq));
}

// ---- gather -------------------------------------------------------------------------------------

void DacAgent::gather(const Replay& replay, Rng& rng, int64_t update_index) {
  Batch& b = *batch_;
  const int B = b.n, Fs = config_.frame_stack, A = config_.action_dim;
  if (replay.config().nstep != 1) throw Error("dac: the replay must hold 1-step transitions (nstep=1)");
  const size_t img = sz(config_.height) * sz(config_.width) * 3 * sz(Fs);
  // Policy rows. With absorbing states the sampled set is every replay transition plus one
  // absorbing transition (s_abs, 0, s_abs) per terminal one (DAC's buffer): draw a replay
  // transition uniformly, keep a non-terminal one with probability 1/2 (else draw again), and turn
  // a terminal one with probability 1/2 into its absorbing copy - uniform over that set.
  for (int i = 0; i < B; ++i) {
    int kind = 0;  // 0 ordinary, 1 terminal (next is absorbing), 2 absorbing -> absorbing
    for (;;) {
      replay.sample(rng, 1, &b.idx[sz(i)]);
      if (!config_.absorbing) break;
      if (!terminal_transition(replay, b.idx[sz(i)].env, b.idx[sz(i)].seq)) {
        if (rng.uniform() < 0.5f) break;
        continue;
      }
      kind = rng.uniform() < 0.5f ? 1 : 2;
      break;
    }
    b.obs_abs[sz(i)] = kind == 2 ? 1.f : 0.f;
    b.next_abs[sz(i)] = kind >= 1 ? 1.f : 0.f;
    const auto [env, seq] = b.idx[sz(i)];
    // With absorbing states every transition bootstraps (the absorbing state's value is learnt);
    // without, a terminal next obs ends it (the replay's discount 0 there).
    b.discount[sz(i)] = config_.absorbing ? config_.gamma : replay.discount(env, seq);
    if (kind == 2) {
      std::fill_n(&b.action[sz(i) * sz(A)], A, 0.f);
    } else {
      std::memcpy(&b.action[sz(i) * sz(A)], replay.action(env, seq), sizeof(float) * sz(A));
    }
  }
  // Expert rows: uniform over the demos' transitions plus one absorbing transition per terminal
  // episode.
  const int64_t N = static_cast<int64_t>(demo_index_.size());
  const int64_t K = config_.absorbing ? static_cast<int64_t>(demo_terminal_eps_.size()) : 0;
  std::vector<std::pair<int, int>> exp_rows(sz(B));
  for (int i = 0; i < B; ++i) {
    const int64_t u = std::min<int64_t>(N + K - 1, static_cast<int64_t>(rng.uniform_double() * double(N + K)));
    if (u < N) {
      exp_rows[sz(i)] = demo_index_[sz(u)];
      b.exp_abs[sz(i)] = 0.f;
      const auto [ep, t] = exp_rows[sz(i)];
      std::memcpy(&b.exp_action[sz(i) * sz(A)], demos_.action(ep, t), sizeof(float) * sz(A));
    } else {
      const int ep = demo_terminal_eps_[sz(u - N)];
      exp_rows[sz(i)] = {ep, demos_.lengths[sz(ep)]};
      b.exp_abs[sz(i)] = 1.f;
      std::fill_n(&b.exp_action[sz(i) * sz(A)], A, 0.f);
    }
  }
  for (auto& cam : cams_) {
    for (int which = 0; which < 3; ++which) {
      const size_t at = sz(cam->index) * 3 + sz(which);
      const uint8_t** frames = b.frames.data() + at * sz(B) * sz(Fs);
      int* shifts = b.shifts.data() + at * sz(B) * 2;
      for (int i = 0; i < B; ++i) {
        for (int f = 0; f < Fs; ++f) {
          const uint8_t* p = nullptr;
          if (which < 2) {
            const auto [env, seq] = b.idx[sz(i)];
            p = replay.stack_frame(env, which == 0 ? seq : replay.next_seq(env, seq), cam->index, f);
          } else {
            p = demos_.stack_frame(exp_rows[sz(i)].first, exp_rows[sz(i)].second, demo_cams_[sz(cam->index)], f);
          }
          frames[sz(i) * sz(Fs) + sz(f)] = p;
        }
      }
      const Purpose p = which == 0 ? kAugObs : which == 1 ? kAugNext : kAugExpert;
      if (config_.augment) {
        kn::draw_shifts(shifts, B, kPad, config_.seed, stream(p, cam->index, update_index), 0);
      } else {
        std::fill_n(shifts, 2 * B, kPad);
      }
      uint8_t* dst = which == 0 ? cam->obs_u8.data() : which == 1 ? cam->next_u8.data() : cam->exp_u8.data();
      kn::random_shift_u8(dst, frames, shifts, B, Fs, config_.height, config_.width, kPad);
    }
  }
  (void)img;
  kn::normal_fill(b.eps_target.data(), b.eps_target.size(), config_.seed, stream(kTargetNoise, 0, update_index), 0);
  Rng mix(config_.seed, stream(kMix, 0, update_index));
  for (int i = 0; i < B; ++i) b.mix[sz(i)] = mix.uniform();
}

LearnerMetrics DacAgent::update(const Replay& replay, Rng& rng, int64_t, int64_t update_index) {
  gather(replay, rng, update_index);
  const DacMetrics m = update_from_batch(update_index);
  LearnerMetrics out;
  out.critic_loss = m.critic_loss;
  out.actor_loss = m.actor_loss;
  out.q_mean = m.q_mean;
  // train.csv has no discriminator columns: kl logs its loss (with the penalty), alpha the
  // penalty, entropy the mean reward log D - log(1 - D) of the policy rows (README, DAC).
  out.kl = m.disc_loss;
  out.alpha = m.penalty;
  out.entropy = m.reward_mean;
  out.actor_step = m.actor_step;
  return out;
}

DacMetrics DacAgent::update_from_batch(int64_t update_index) {
  DacMetrics m;
  encode();
  disc_loss_backward(m);
  disc_step();
  critic_target(m);
  critic_loss_backward(m);
  critic_step();
  if (update_index % config_.actor_every == 0) {
    actor_loss_backward(m);
    actor_step();
    m.actor_step = true;
  }
  if (update_index % config_.target_every == 0) {
    soft_update();
    m.target_step = true;
  }
  return m;
}

// ---- stages -------------------------------------------------------------------------------------

void DacAgent::encode() {
  Batch& b = *batch_;
  const int B = b.n, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_;
  for (auto& cam : cams_) {
    const size_t at = sz(cam->index) * sz(B) * sz(F);
    const float* f = cam->enc->forward(cam->ps, *cam->enc_acts, cam->obs_u8.data(), B);
    std::memcpy(b.zp.data() + at, cam->trunk->forward(cam->ps, *cam->trunk_acts, f, B), sizeof(float) * sz(B) * sz(F));
    f = cam->enc->forward(cam->ps, *cam->exp_enc_acts, cam->exp_u8.data(), B);
    std::memcpy(b.ze.data() + at, cam->trunk->forward(cam->ps, *cam->exp_trunk_acts, f, B), sizeof(float) * sz(B) * sz(F));
    f = cam->target_enc->forward(cam->target_ps, *cam->target_enc_acts, cam->next_u8.data(), B);
    std::memcpy(b.zn.data() + at, cam->target_trunk->forward(cam->target_ps, *cam->target_trunk_acts, f, B),
                sizeof(float) * sz(B) * sz(F));
  }
  represent(b.repr_p.data(), b.zp.data(), b.obs_abs.data(), B);
  represent(b.repr_e.data(), b.ze.data(), b.exp_abs.data(), B);
  represent(b.repr_n.data(), b.zn.data(), b.next_abs.data(), B);
  const kn::ConcatPart pp[2] = {{b.repr_p.data(), R}, {b.action.data(), A}};
  kn::concat_rows(b.x_p.data(), pp, 2, B);
  const kn::ConcatPart pe[2] = {{b.repr_e.data(), R}, {b.exp_action.data(), A}};
  kn::concat_rows(b.x_e.data(), pe, 2, B);
  const size_t X = sz(R + A);
  for (int i = 0; i < B; ++i) {
    const float u = b.mix[sz(i)];
    for (size_t j = 0; j < X; ++j) {
      b.x_mix[sz(i) * X + j] = u * b.x_e[sz(i) * X + j] + (1.f - u) * b.x_p[sz(i) * X + j];
    }
  }
}

double DacAgent::disc_loss_backward(DacMetrics& m) {
  Batch& b = *batch_;
  disc_ps_.zero_grad();
  const DiscLoss d = discriminator_loss_backward(*disc_, disc_ps_, *b.disc_acts, *b.gp_acts, b.x_e.data(),
                                                 b.x_p.data(), b.x_mix.data(), b.n, config_.gp_weight,
                                                 b.disc_scratch);
  m.disc_loss = d.loss;
  m.penalty = d.penalty;
  m.grad_norm = d.grad_norm;
  m.expert_d = d.expert_d;
  m.policy_d = d.policy_d;
  double pa = 0, ea = 0;
  for (int i = 0; i < b.n; ++i) {
    pa += b.obs_abs[sz(i)];
    ea += b.exp_abs[sz(i)];
  }
  m.absorbing_policy = pa / b.n;
  m.absorbing_expert = ea / b.n;
  return d.loss;
}

void DacAgent::disc_step() { disc_ps_.adam_step({config_.lr, 0.9, 0.999, 1e-8}); }

void DacAgent::critic_target(DacMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, A = config_.action_dim, R = repr_dim_;
  // r = log D - log(1 - D) = h, from the updated discriminator.
  const float* h = disc_->forward(disc_ps_, *b.disc_acts, b.x_p.data(), B);
  double rs = 0;
  for (int i = 0; i < B; ++i) {
    b.reward[sz(i)] = h[i];
    rs += h[i];
  }
  m.reward_mean = rs / B;
  // a' = clip(pi'(repr') + clip(sigma eps, +-c), +-1) with the target actor on target features.
  const float* pre = actor_t_->forward(actor_target_ps_, *b.actor_acts, b.repr_n.data(), B);
  const float sig = config_.target_noise, clip = config_.target_clip;
  for (size_t i = 0; i < sz(B) * sz(A); ++i) {
    const float noise = std::clamp(sig * b.eps_target[i], -clip, clip);
    b.a[i] = std::clamp(std::tanh(pre[i]) + noise, -1.f, 1.f);
  }
  const kn::ConcatPart parts[2] = {{b.repr_n.data(), R}, {b.a.data(), A}};
  kn::concat_rows(b.x_n.data(), parts, 2, B);
  std::memcpy(b.q1.data(), q1_t_->forward(critic_target_ps_, *b.q1_acts, b.x_n.data(), B), sizeof(float) * sz(B));
  std::memcpy(b.q2.data(), q2_t_->forward(critic_target_ps_, *b.q2_acts, b.x_n.data(), B), sizeof(float) * sz(B));
  kn::min_forward(b.qmin.data(), b.q1.data(), b.q2.data(), sz(B));
  double ys = 0;
  // With absorbing states no termination mask: a terminal transition leads to the absorbing
  // state, whose value is learnt (DAC); a time limit bootstraps as always.
  for (int i = 0; i < B; ++i) {
    b.y[sz(i)] = b.reward[sz(i)] + b.discount[sz(i)] * b.qmin[sz(i)];
    ys += b.y[sz(i)];
  }
  m.target_mean = ys / B;
}

double DacAgent::critic_loss_backward(DacMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, F = config_.feature_dim, A = config_.action_dim, R = repr_dim_, C = num_cameras();
  std::memcpy(b.q1.data(), q1_->forward(critic_ps_, *b.q1_acts, b.x_p.data(), B), sizeof(float) * sz(B));
  std::memcpy(b.q2.data(), q2_->forward(critic_ps_, *b.q2_acts, b.x_p.data(), B), sizeof(float) * sz(B));
  std::fill(b.dq1.begin(), b.dq1.end(), 0.f);
  std::fill(b.dq2.begin(), b.dq2.end(), 0.f);
  m.critic_loss = kn::mse_loss(b.dq1.data(), b.q1.data(), b.y.data(), sz(B)) +
                  kn::mse_loss(b.dq2.data(), b.q2.data(), b.y.data(), sz(B));
  double qs = 0;
  for (int i = 0; i < B; ++i) qs += 0.5 * (b.q1[sz(i)] + b.q2[sz(i)]);
  m.q_mean = qs / B;
  critic_ps_.zero_grad();
  for (auto& cam : cams_) cam->ps.zero_grad();
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  q2_->backward(critic_ps_, *b.q2_acts, b.dq2.data(), b.dx2.data());
  for (size_t i = 0; i < b.dx1.size(); ++i) b.dx1[i] += b.dx2[i];
  // d repr -> d z per camera (absorbing rows' features are constant 0: no gradient).
  for (int i = 0; i < B; ++i) {
    const float keep = b.obs_abs[sz(i)] > 0.f ? 0.f : 1.f;
    for (int c = 0; c < C; ++c) {
      for (int j = 0; j < F; ++j) {
        b.dz[(sz(c) * sz(B) + sz(i)) * sz(F) + sz(j)] = keep * b.dx1[sz(i) * sz(R + A) + sz(c) * sz(F) + sz(j)];
      }
    }
  }
  for (auto& cam : cams_) {
    cam->trunk->backward(cam->ps, *cam->trunk_acts, b.dz.data() + sz(cam->index) * sz(B) * sz(F), cam->denc.data());
    cam->enc->backward(cam->ps, *cam->enc_acts, cam->denc.data());
  }
  return m.critic_loss;
}

void DacAgent::critic_step() {
  const kn::AdamConfig adam{config_.lr, 0.9, 0.999, 1e-8};
  critic_ps_.adam_step(adam);
  for (auto& cam : cams_) cam->ps.adam_step(adam);
}

double DacAgent::actor_loss_backward(DacMetrics& m) {
  Batch& b = *batch_;
  const int B = b.n, A = config_.action_dim, R = repr_dim_;
  // The features encoded before the critic step, detached (the actor never trains the encoder).
  const float* pre = actor_->forward(actor_ps_, *b.actor_acts, b.repr_p.data(), B);
  for (size_t i = 0; i < sz(B) * sz(A); ++i) b.a[i] = std::tanh(pre[i]);
  const kn::ConcatPart parts[2] = {{b.repr_p.data(), R}, {b.a.data(), A}};
  kn::concat_rows(b.x_n.data(), parts, 2, B);
  const float* q = q1_->forward(critic_ps_, *b.q1_acts, b.x_n.data(), B);
  double loss = 0;
  for (int i = 0; i < B; ++i) loss -= q[i];
  m.actor_loss = loss / B;
  // d/da of -mean Q1 (the critic's own gradients land in its store and are zeroed before its
  // next step), then through tanh.
  std::fill(b.dq1.begin(), b.dq1.end(), -1.f / static_cast<float>(B));
  q1_->backward(critic_ps_, *b.q1_acts, b.dq1.data(), b.dx1.data());
  for (int i = 0; i < B; ++i) {
    for (int j = 0; j < A; ++j) {
      const size_t k = sz(i) * sz(A) + sz(j);
      const float a = b.a[k];
      b.dpre[k] = b.dx1[sz(i) * sz(R + A) + sz(R) + sz(j)] * (1.f - a * a);
    }
  }
  actor_ps_.zero_grad();
  actor_->backward(actor_ps_, *b.actor_acts, b.dpre.data(), nullptr);
  return m.actor_loss;
}

void DacAgent::actor_step() { actor_ps_.adam_step({config_.lr, 0.9, 0.999, 1e-8}); }

void DacAgent::soft_update() {
  for (auto& cam : cams_) cam->target_ps.soft_update_from(cam->ps, config_.tau);
  critic_target_ps_.soft_update_from(critic_ps_, config_.tau);
  actor_target_ps_.soft_update_from(actor_ps_, config_.tau);
}

// ---- acting -------------------------------------------------------------------------------------

void DacAgent::act(float* actions, const uint8_t* const* frames, const float*, int n, int64_t, bool eval,
                   uint64_t counter) {
  if (n < 1 || n > config_.max_act_batch) {
    throw Error("dac: act() for " + std::to_string(n) + " envs, built for at most " +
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
    const float* z = cam->trunk->forward(cam->ps, *cam->act_trunk_acts, f, n);
    std::memcpy(b.act_z.data() + sz(cam->index) * sz(n) * sz(F), z, sizeof(float) * sz(n) * sz(F));
  }
  represent(b.act_repr.data(), b.act_z.data(), nullptr, n);
  const float* pre = actor_->forward(actor_ps_, *b.act_actor_acts, b.act_repr.data(), n);
  if (!eval) {
    kn::normal_fill(b.act_eps.data(), sz(n) * sz(A), config_.seed, stream(kActNoise, 0, static_cast<int64_t>(counter)), 0);
  }
  for (size_t i = 0; i < sz(n) * sz(A); ++i) {
    const float a = std::tanh(pre[i]);
    actions[i] = eval ? a : std::clamp(a + config_.expl_std * b.act_eps[i], -1.f, 1.f);
  }
}

double DacAgent::update_flops() const {
  const double B = config_.batch, actor_share = 1.0 / config_.actor_every;
  double f = 0;
  for (const auto& cam : cams_) {
    const auto& convs = cam->enc->convs();
    for (size_t l = 0; l < convs.size(); ++l) {
      const auto& d = convs[l].dims;
      const double fwd = 2.0 * 9 * d.cin * d.cout * d.oh * d.ow;  // per sample
      // forwards: obs, expert obs, next obs (target); backward on obs: weight gradient, input
      // gradient (not for the first layer)
      f += fwd * (3 * B + B * (l == 0 ? 1 : 2));
    }
    const double t = 2.0 * cam->trunk->in_dim() * cam->trunk->width();
    f += t * (3 * B + 2 * B);
  }
  const double R = repr_dim_, A = config_.action_dim;
  auto mlp = [](double in, double h, double out) { return 2.0 * (in * h + h * h + h * out); };
  const double actor = mlp(R, config_.actor_hidden, A), q = mlp(R + A, config_.critic_hidden, 1);
  const double disc = mlp(R + A, config_.disc_hidden, 1);
  // discriminator: forward + backward on 2B, the penalty ~ 3 passes on B, the reward forward on B;
  // target actor + 2 target heads forward on B; 2 heads forward + backward on B; actor step:
  // actor forward + backward and Q1 forward + input backward on B.
  f += disc * (2 * B * 3 + 3 * B + B) + actor * B + 2 * q * B + 2 * q * 3 * B +
       actor_share * (actor * 3 * B + q * 3 * B);
  return f;
}

}  // namespace hands::learn
