// The ResNet-18 Gaussian policy (resnet.hpp).
#include "learn/nn/resnet.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include "core/error.hpp"

namespace hands::learn {
namespace kn = hands::kernels;

namespace {
size_t sz(int64_t x) { return static_cast<size_t>(x); }
size_t map_size(const kn::ConvDims& d) { return sz(int64_t{d.oh} * d.ow * d.cout); }
size_t in_size(const kn::ConvDims& d) { return sz(int64_t{d.ih} * d.iw * d.cin); }
}  // namespace

int ResNetPolicy::add_convbn(int ih, int iw, int cin, int cout, int k, int stride, int pad) {
  ConvBn c;
  c.dims = kn::make_conv_dims(ih, iw, cin, cout, k, stride, pad);
  c.w = ps_.reserve(sz(int64_t{k} * k * cin * cout));
  c.gamma = ps_.reserve(sz(cout));
  c.beta = ps_.reserve(sz(cout));
  c.running = running_size_;
  running_size_ += sz(2 * int64_t{cout});
  cbs_.push_back(c);
  return static_cast<int>(cbs_.size()) - 1;
}

ResNetPolicy::ResNetPolicy(const ResNetPolicyConfig& cfg) : cfg_(cfg) {
  if (cfg.height < 8 || cfg.width < 8) throw Error("resnet: images must be at least 8 x 8");
  if (cfg.base_width < 1 || cfg.feature_dim < 1 || cfg.proprio_dim < 0 || cfg.action_dim < 1) {
    throw Error("resnet: widths must be >= 1 (proprio >= 0)");
  }
  for (int h : cfg.hidden) {
    if (h < 1) throw Error("resnet: MLP widths must be >= 1");
  }
  const int w0 = cfg.base_width;
  add_convbn(cfg.height, cfg.width, 3, w0, 7, 2, 3);
  const kn::ConvDims& sd = cbs_[0].dims;
  pool_h_ = (sd.oh - 1) / 2 + 1;
  pool_w_ = (sd.ow - 1) / 2 + 1;
  int h = pool_h_, w = pool_w_, c = w0;
  for (int stage = 0; stage < 4; ++stage) {
    const int cout = w0 << stage;
    for (int b = 0; b < 2; ++b) {
      const int stride = stage > 0 && b == 0 ? 2 : 1;
      ResBlock blk;
      blk.c1 = add_convbn(h, w, c, cout, 3, stride, 1);
      const kn::ConvDims d1 = cbs_[sz(blk.c1)].dims;
      blk.c2 = add_convbn(d1.oh, d1.ow, cout, cout, 3, 1, 1);
      if (stride != 1 || c != cout) blk.down = add_convbn(h, w, c, cout, 1, stride, 0);
      blocks_.push_back(blk);
      h = d1.oh;
      w = d1.ow;
      c = cout;
    }
  }
  final_c_ = c;
  final_hw_ = h * w;
  const kn::Precision p = cfg.precision;
  img_ = Linear(ps_, c, cfg.feature_dim, p);
  int in = cfg.proprio_dim + cfg.feature_dim;
  for (int hd : cfg.hidden) {
    mlp_.emplace_back(ps_, in, hd, p);
    in = hd;
  }
  head_ = Linear(ps_, in, cfg.action_dim, p);
  log_std_ = ps_.reserve(sz(cfg.action_dim));
  ps_.finalize();
  running_.assign(running_size_, 0.0f);
  init(0);
}

void ResNetPolicy::init(uint64_t seed) {
  const float gain = std::sqrt(2.0f);
  uint64_t stream = 0;
  for (const ConvBn& c : cbs_) {
    const kn::ConvDims& d = c.dims;
    // torch's (Cout, Cin K K) orthogonal matrix, stored as (K, K, Cin, Cout).
    std::vector<float> m(sz(int64_t{d.cout} * d.cin * d.k * d.k));
    kn::orthogonal_init(m.data(), d.cout, d.cin * d.k * d.k, gain, seed, stream++);
    float* w = ps_.param(c.w);
    for (int co = 0; co < d.cout; ++co)
      for (int ci = 0; ci < d.cin; ++ci)
        for (int t = 0; t < d.k * d.k; ++t)
          w[(sz(t) * sz(d.cin) + sz(ci)) * sz(d.cout) + sz(co)] =
              m[(sz(co) * sz(d.cin) + sz(ci)) * sz(d.k * d.k) + sz(t)];
    std::fill(ps_.param(c.gamma), ps_.param(c.gamma) + d.cout, 1.0f);
    std::fill(ps_.param(c.beta), ps_.param(c.beta) + d.cout, 0.0f);
    std::fill(running_.begin() + static_cast<std::ptrdiff_t>(c.running),
              running_.begin() + static_cast<std::ptrdiff_t>(c.running + sz(d.cout)), 0.0f);
    std::fill(running_.begin() + static_cast<std::ptrdiff_t>(c.running + sz(d.cout)),
              running_.begin() + static_cast<std::ptrdiff_t>(c.running + sz(2 * int64_t{d.cout})), 1.0f);
  }
  img_.init(ps_, gain, seed, stream++);
  for (const Linear& l : mlp_) l.init(ps_, gain, seed, stream++);
  head_.init(ps_, 0.01f, seed, stream++);
  std::fill(ps_.param(log_std_), ps_.param(log_std_) + cfg_.action_dim, 0.0f);
}

ResNetPolicy::Acts::Acts(const ResNetPolicy& net, int mb) : max_batch(mb) {
  if (mb < 1) throw Error("resnet: max_batch must be >= 1");
  size_t biggest = 0;
  for (const ConvBn& c : net.cbs_) {
    t.emplace_back(map_size(c.dims) * sz(mb));
    y.emplace_back(map_size(c.dims) * sz(mb));
    mean.emplace_back(sz(c.dims.cout));
    rstd.emplace_back(sz(c.dims.cout));
    biggest = std::max({biggest, map_size(c.dims), in_size(c.dims)});
  }
  const size_t pooled = sz(int64_t{net.pool_h_} * net.pool_w_ * net.cfg_.base_width);
  pool.resize(pooled * sz(mb));
  pool_arg.resize(pool.size());
  avg.resize(sz(net.final_c_) * sz(mb));
  feat.resize(sz(net.cfg_.feature_dim) * sz(mb));
  cat.resize(sz(net.cfg_.feature_dim + net.cfg_.proprio_dim) * sz(mb));
  size_t widest = cat.size() / sz(mb);
  for (int hd : net.cfg_.hidden) {
    h.emplace_back(sz(hd) * sz(mb));
    widest = std::max(widest, sz(hd));
  }
  widest = std::max({widest, sz(net.final_c_), sz(net.cfg_.action_dim)});
  mu.resize(sz(net.cfg_.action_dim) * sz(mb));
  for (auto* g : {&g0, &g1, &g2, &g3}) g->resize(biggest * sz(mb));
  gh0.resize(widest * sz(mb));
  gh1.resize(widest * sz(mb));
}

void ResNetPolicy::convbn_forward(Acts& a, int idx, const float* x, const uint8_t* x8,
                                  const float* res, bool relu, const kn::Table& k) {
  const ConvBn& c = cbs_[sz(idx)];
  float* t = a.t[sz(idx)].data();
  const kn::Precision p = cfg_.precision;
  if (x8) {
    kn::conv_forward_u8(t, x8, ps_.param(c.w), c.dims, a.batch, a.ws, k, p);
  } else {
    kn::conv_forward(t, x, ps_.param(c.w), c.dims, a.batch, a.ws, k, p);
  }
  const int64_t rows = int64_t{a.batch} * c.dims.oh * c.dims.ow;
  float* rm = running_.data() + c.running;
  float* rv = rm + c.dims.cout;
  if (a.train) {
    kn::batchnorm_forward_train(a.y[sz(idx)].data(), a.mean[sz(idx)].data(), a.rstd[sz(idx)].data(),
                                rm, rv, t, ps_.param(c.gamma), ps_.param(c.beta), res, relu, rows,
                                c.dims.cout, kn::kBatchNormMomentum, kn::kBatchNormEps, k);
  } else {
    kn::batchnorm_forward_eval(a.y[sz(idx)].data(), a.mean[sz(idx)].data(), a.rstd[sz(idx)].data(),
                               rm, rv, t, ps_.param(c.gamma), ps_.param(c.beta), res, relu, rows,
                               c.dims.cout, kn::kBatchNormEps, k);
  }
}

const float* ResNetPolicy::forward(Acts& a, const uint8_t* obs, const float* proprio, int batch,
                                   bool train, const kn::Table& k) {
  if (batch < 1 || batch > a.max_batch) throw Error("resnet: batch must be in [1, max_batch]");
  a.batch = batch;
  a.train = train;
  a.obs = obs;
  a.proprio = proprio;
  convbn_forward(a, 0, nullptr, obs, nullptr, true, k);
  const kn::ConvDims& sd = cbs_[0].dims;
  kn::maxpool3x3s2_forward(a.pool.data(), a.pool_arg.data(), a.y[0].data(), batch, sd.oh, sd.ow,
                           sd.cout);
  const float* x = a.pool.data();
  for (const ResBlock& b : blocks_) {
    convbn_forward(a, b.c1, x, nullptr, nullptr, true, k);
    const float* res = x;
    if (b.down >= 0) {
      convbn_forward(a, b.down, x, nullptr, nullptr, false, k);
      res = a.y[sz(b.down)].data();
    }
    convbn_forward(a, b.c2, a.y[sz(b.c1)].data(), nullptr, res, true, k);
    x = a.y[sz(b.c2)].data();
  }
  kn::avgpool_forward(a.avg.data(), x, batch, final_hw_, final_c_);
  img_.forward(ps_, a.feat.data(), a.avg.data(), batch, k);
  const kn::ConcatPart parts[2] = {{proprio, cfg_.proprio_dim}, {a.feat.data(), cfg_.feature_dim}};
  if (cfg_.proprio_dim > 0) {
    kn::concat_rows(a.cat.data(), parts, 2, batch);
  } else {
    std::copy(a.feat.begin(), a.feat.begin() + static_cast<std::ptrdiff_t>(sz(batch) * sz(cfg_.feature_dim)), a.cat.begin());
  }
  const float* hin = a.cat.data();
  for (size_t i = 0; i < mlp_.size(); ++i) {
    float* ho = a.h[i].data();
    mlp_[i].forward(ps_, ho, hin, batch, k);
    kn::tanh_forward(ho, ho, sz(batch) * sz(mlp_[i].out));
    hin = ho;
  }
  head_.forward(ps_, a.mu.data(), hin, batch, k);
  return a.mu.data();
}

ResNetPolicy::Loss ResNetPolicy::loss(const Acts& a, const float* actions) const {
  const int A = cfg_.action_dim;
  const float* ls = ps_.param(log_std_);
  const double half_log_2pi = 0.5 * std::log(2.0 * std::numbers::pi);
  double ent = 0.0, sum_logp = 0.0;
  for (int i = 0; i < A; ++i) ent += 0.5 + half_log_2pi + ls[i];
  for (int b = 0; b < a.batch; ++b) {
    for (int i = 0; i < A; ++i) {
      const double s = std::exp(static_cast<double>(ls[i]));
      const double z = (actions[sz(b) * sz(A) + sz(i)] - a.mu[sz(b) * sz(A) + sz(i)]) / s;
      sum_logp += -0.5 * z * z - ls[i] - half_log_2pi;
    }
  }
  Loss l;
  l.nll = -sum_logp / a.batch;
  l.entropy = ent;
  l.loss = l.nll - cfg_.entropy_coef * ent;
  return l;
}

void ResNetPolicy::convbn_backward(Acts& a, int idx, const float* dy, float* dx, float* dres,
                                   float* dt, const float* x, const uint8_t* x8, bool relu,
                                   const kn::Table& k) {
  const ConvBn& c = cbs_[sz(idx)];
  const int64_t rows = int64_t{a.batch} * c.dims.oh * c.dims.ow;
  kn::batchnorm_backward(dt, dres, ps_.grad(c.gamma), ps_.grad(c.beta), dy, a.y[sz(idx)].data(),
                         a.t[sz(idx)].data(), a.mean[sz(idx)].data(), a.rstd[sz(idx)].data(),
                         ps_.param(c.gamma), relu, a.train, rows, c.dims.cout, k);
  const kn::Precision p = cfg_.precision;
  if (x8) {
    kn::conv_backward_weight_u8(ps_.grad(c.w), x8, dt, c.dims, a.batch, a.ws, k, p);
  } else {
    kn::conv_backward_weight(ps_.grad(c.w), x, dt, c.dims, a.batch, a.ws, k, p);
  }
  if (dx) kn::conv_backward_input(dx, dt, ps_.param(c.w), c.dims, a.batch, a.ws, k, p);
}

ResNetPolicy::Loss ResNetPolicy::backward(Acts& a, const float* actions, const kn::Table& k) {
  if (a.batch < 1) throw Error("resnet: backward before forward");
  const Loss l = loss(a, actions);
  const int B = a.batch, A = cfg_.action_dim;
  const float* ls = ps_.param(log_std_);
  float* gls = ps_.grad(log_std_);
  // d loss / d mu = (mu - a) / (sigma^2 B); d loss / d log_std = mean_b (1 - z^2) - coef.
  float* dmu = a.gh0.data();
  for (int i = 0; i < A; ++i) {
    const double var = std::exp(2.0 * static_cast<double>(ls[i]));
    double g = 0.0;
    for (int b = 0; b < B; ++b) {
      const size_t o = sz(b) * sz(A) + sz(i);
      const double diff = static_cast<double>(a.mu[o]) - actions[o];
      dmu[o] = static_cast<float>(diff / (var * B));
      g += 1.0 - diff * diff / var;
    }
    gls[i] += static_cast<float>(g / B - cfg_.entropy_coef);
  }
  // Head and MLP (Tanh).
  float* cur = a.gh0.data();
  float* nxt = a.gh1.data();
  const float* hin = mlp_.empty() ? a.cat.data() : a.h.back().data();
  head_.backward(ps_, nxt, cur, hin, B, k);
  std::swap(cur, nxt);
  for (size_t i = mlp_.size(); i-- > 0;) {
    const float* ho = a.h[i].data();
    kn::tanh_backward(cur, cur, ho, sz(B) * sz(mlp_[i].out));
    const float* xin = i == 0 ? a.cat.data() : a.h[i - 1].data();
    mlp_[i].backward(ps_, nxt, cur, xin, B, k);
    std::swap(cur, nxt);
  }
  // cur: d cat (B, P + F); the image part goes back through img_ and the pooling.
  float* dfeat = nxt;
  if (cfg_.proprio_dim > 0) {
    const kn::ConcatGrad parts[2] = {{nullptr, cfg_.proprio_dim}, {dfeat, cfg_.feature_dim}};
    kn::concat_rows_backward(parts, 2, cur, B);
  } else {
    std::copy(cur, cur + sz(B) * sz(cfg_.feature_dim), dfeat);
  }
  float* davg = cur;
  img_.backward(ps_, davg, dfeat, a.avg.data(), B, k);
  float* gx = a.g0.data();  // gradient w.r.t. the current block's output
  kn::avgpool_backward(gx, davg, B, final_hw_, final_c_);
  float* gin = a.g1.data();   // the block input's gradient
  float* gt = a.g2.data();    // conv-output gradient scratch
  float* gmid = a.g3.data();  // c1's output gradient / the shortcut's
  for (size_t bi = blocks_.size(); bi-- > 0;) {
    const ResBlock& b = blocks_[bi];
    const float* xin = bi == 0 ? a.pool.data() : a.y[sz(blocks_[bi - 1].c2)].data();
    // c2: its BN's output gradient gx passes the ReLU; the residual gets the same (dres).
    const bool down = b.down >= 0;
    // Without a downsample, the shortcut's gradient lands directly in gin.
    convbn_backward(a, b.c2, gx, gmid, down ? gx : gin, gt, a.y[sz(b.c1)].data(), nullptr, true,
                    k);
    // gmid = d y(c1); gx now (down) holds d y(down) = dres, which the ReLU mask already applied.
    if (down) convbn_backward(a, b.down, gx, gin, nullptr, gt, xin, nullptr, false, k);
    // c1 adds its input gradient to gin: compute into gx (free now) and sum.
    convbn_backward(a, b.c1, gmid, gx, nullptr, gt, xin, nullptr, true, k);
    const size_t n = sz(B) * in_size(cbs_[sz(b.c1)].dims);
    for (size_t i = 0; i < n; ++i) gx[i] += gin[i];
  }
  // gx: d pool; back through the max-pool and the stem (no input gradient).
  const kn::ConvDims& sd = cbs_[0].dims;
  kn::maxpool3x3s2_backward(gin, gx, a.pool_arg.data(), B, sd.oh, sd.ow, sd.cout);
  convbn_backward(a, 0, gin, nullptr, nullptr, gt, nullptr, a.obs, true, k);
  return l;
}

std::vector<ResNetPolicy::Tensor> ResNetPolicy::tensors() const {
  std::vector<Tensor> out;
  auto add_cb = [&](const std::string& conv, const std::string& bn, const ConvBn& c) {
    const kn::ConvDims& d = c.dims;
    out.push_back({conv + ".weight", c.w, {d.cout, d.cin, d.k, d.k}, Tensor::conv, false});
    out.push_back({bn + ".weight", c.gamma, {d.cout}, Tensor::plain, false});
    out.push_back({bn + ".bias", c.beta, {d.cout}, Tensor::plain, false});
    out.push_back({bn + ".running_mean", c.running, {d.cout}, Tensor::plain, true});
    out.push_back({bn + ".running_var", c.running + sz(d.cout), {d.cout}, Tensor::plain, true});
  };
  add_cb("resnet.conv1", "resnet.bn1", cbs_[0]);
  for (size_t i = 0; i < blocks_.size(); ++i) {
    const std::string p = "resnet.layer" + std::to_string(i / 2 + 1) + "." + std::to_string(i % 2);
    add_cb(p + ".conv1", p + ".bn1", cbs_[sz(blocks_[i].c1)]);
    add_cb(p + ".conv2", p + ".bn2", cbs_[sz(blocks_[i].c2)]);
    if (blocks_[i].down >= 0) add_cb(p + ".downsample.0", p + ".downsample.1", cbs_[sz(blocks_[i].down)]);
  }
  auto add_lin = [&](const std::string& n, const Linear& l) {
    out.push_back({n + ".weight", l.w, {l.out, l.in}, Tensor::plain, false});
    out.push_back({n + ".bias", l.b, {l.out}, Tensor::plain, false});
  };
  add_lin("img_linear", img_);
  for (size_t i = 0; i < mlp_.size(); ++i) add_lin("mlp." + std::to_string(2 * i), mlp_[i]);
  add_lin("action_net", head_);
  out.push_back({"log_std", log_std_, {cfg_.action_dim}, Tensor::plain, false});
  return out;
}

std::vector<float> ResNetPolicy::to_torch(const Tensor& t, bool grad) const {
  size_t n = 1;
  for (int64_t s : t.shape) n *= sz(s);
  if (t.running && grad) throw Error("resnet: running statistics have no gradient");
  const float* src = t.running ? running_.data() + t.off : grad ? ps_.grad(t.off) : ps_.param(t.off);
  std::vector<float> v(n);
  if (t.kind == Tensor::conv) {
    const int64_t co_n = t.shape[0], ci_n = t.shape[1], kk = t.shape[2] * t.shape[3];
    for (int64_t co = 0; co < co_n; ++co)
      for (int64_t ci = 0; ci < ci_n; ++ci)
        for (int64_t p = 0; p < kk; ++p) v[sz((co * ci_n + ci) * kk + p)] = src[sz((p * ci_n + ci) * co_n + co)];
  } else {
    std::copy(src, src + n, v.begin());
  }
  return v;
}

void ResNetPolicy::from_torch(const Tensor& t, const float* v) {
  size_t n = 1;
  for (int64_t s : t.shape) n *= sz(s);
  float* dst = t.running ? running_.data() + t.off : ps_.param(t.off);
  if (t.kind == Tensor::conv) {
    const int64_t co_n = t.shape[0], ci_n = t.shape[1], kk = t.shape[2] * t.shape[3];
    for (int64_t co = 0; co < co_n; ++co)
      for (int64_t ci = 0; ci < ci_n; ++ci)
        for (int64_t p = 0; p < kk; ++p) dst[sz((p * ci_n + ci) * co_n + co)] = v[sz((co * ci_n + ci) * kk + p)];
  } else {
    std::copy(v, v + n, dst);
  }
}

double ResNetPolicy::conv_macs() const {
  double m = 0.0;
  for (const ConvBn& c : cbs_) {
    const kn::ConvDims& d = c.dims;
    m += static_cast<double>(d.oh) * d.ow * d.cout * d.k * d.k * d.cin;
  }
  return m;
}

double ResNetPolicy::conv1_macs() const {
  const kn::ConvDims& d = cbs_[0].dims;
  return static_cast<double>(d.oh) * d.ow * d.cout * d.k * d.k * d.cin;
}

}  // namespace hands::learn
