#include "learn/nn/layers.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.hpp"
#include "learn/kernels/profile.hpp"

namespace hands::learn {

namespace kn = hands::kernels;
namespace prof = hands::kernels::profile;

namespace {

void check_batch(int batch, int max_batch, const char* who) {
  if (batch < 1 || batch > max_batch) {
    throw Error(std::string(who) + ": batch " + std::to_string(batch) + " outside [1, " +
                std::to_string(max_batch) + "]");
  }
}

size_t image_size(const kn::Conv3x3Dims& d) { return static_cast<size_t>(d.oh) * d.ow * d.cout; }

}  // namespace

// ---- ConvRelu, Linear -------------------------------------------------------------------------

ConvRelu::ConvRelu(ParamStore& ps, const kn::Conv3x3Dims& d)
    : dims(d),
      w(ps.reserve(static_cast<size_t>(9) * d.cin * d.cout)),
      b(ps.reserve(static_cast<size_t>(d.cout))) {}

void ConvRelu::init(ParamStore& ps, float gain, uint64_t seed, uint64_t stream) const {
  // PyTorch's weight is (Cout, Cin, 3, 3), orthogonal as a (Cout, Cin * 9) matrix; ours is
  // (3, 3, Cin, Cout).
  const int cols = 9 * dims.cin;
  std::vector<float> flat(static_cast<size_t>(dims.cout) * cols);
  kn::orthogonal_init(flat.data(), dims.cout, cols, gain, seed, stream);
  float* wp = ps.param(w);
  for (int co = 0; co < dims.cout; ++co) {
    for (int ci = 0; ci < dims.cin; ++ci) {
      for (int k = 0; k < 9; ++k) {
        wp[(static_cast<size_t>(k) * dims.cin + ci) * dims.cout + co] =
            flat[static_cast<size_t>(co) * cols + ci * 9 + k];
      }
    }
  }
  std::fill(ps.param(b), ps.param(b) + dims.cout, 0.0f);
}

Linear::Linear(ParamStore& ps, int in_dim, int out_dim, kn::Precision p)
    : in(in_dim),
      out(out_dim),
      w(ps.reserve(static_cast<size_t>(in_dim) * out_dim)),
      b(ps.reserve(static_cast<size_t>(out_dim))),
      precision(p) {
  if (in_dim < 1 || out_dim < 1) throw Error("Linear: sizes must be >= 1");
}

void Linear::init(ParamStore& ps, float gain, uint64_t seed, uint64_t stream) const {
  kn::orthogonal_init(ps.param(w), out, in, gain, seed, stream);
  std::fill(ps.param(b), ps.param(b) + out, 0.0f);
}

void Linear::forward(const ParamStore& ps, float* y, const float* x, int batch,
                     const kn::Table& k) const {
  const prof::Scope timer(profile_name, -1, " fwd");
  kn::linear_forward(y, x, ps.param(w), ps.param(b), batch, in, out, k, precision);
}

void Linear::backward(ParamStore& ps, float* dx, const float* dy, const float* x, int batch,
                      const kn::Table& k) const {
  const prof::Scope timer(profile_name, -1, " bwd");
  kn::linear_backward(dx, ps.grad(w), ps.grad(b), dy, x, ps.param(w), batch, in, out, k,
                      precision);
}

// ---- Encoder ----------------------------------------------------------------------------------

Encoder::Encoder(ParamStore& ps, const Config& cfg) : cfg_(cfg) {
  if (cfg.layers < 1) throw Error("Encoder: layers must be >= 1");
  int h = cfg.height, w = cfg.width, c = cfg.channels;
  for (int i = 0; i < cfg.layers; ++i) {
    const kn::Conv3x3Dims d = kn::make_conv3x3_dims(h, w, c, cfg.filters, i == 0 ? 2 : 1);
    convs_.emplace_back(ps, d);
    h = d.oh;
    w = d.ow;
    c = d.cout;
  }
}

void Encoder::init(ParamStore& ps, uint64_t seed, uint64_t stream) const {
  for (size_t i = 0; i < convs_.size(); ++i) {
    convs_[i].init(ps, std::sqrt(2.0f), seed, stream + i);
  }
}

int Encoder::out_dim() const {
  const kn::Conv3x3Dims& d = convs_.back().dims;
  return d.oh * d.ow * d.cout;
}

Encoder::Acts::Acts(const Encoder& enc, int max_batch_, bool with_grad_)
    : max_batch(max_batch_), with_grad(with_grad_) {
  size_t largest = 0;
  for (const ConvRelu& c : enc.convs()) {
    a.emplace_back(image_size(c.dims) * max_batch);
    largest = std::max(largest, image_size(c.dims) * max_batch);
    if (with_grad) ws.emplace_back(c.dims, max_batch);
  }
  if (with_grad) g.assign(2, std::vector<float>(largest));
}

const float* Encoder::forward(const ParamStore& ps, Acts& acts, const uint8_t* obs, int batch,
                              const kn::Table& k) const {
  check_batch(batch, acts.max_batch, "Encoder::forward");
  acts.obs = obs;
  acts.batch = batch;
  const kn::Precision p = cfg_.precision;
  const size_t last = convs_.size() - 1;
  acts.piped = p == kn::Precision::bf16 && kn::bf16_pipeline() && last > 0;
  if (acts.piped && acts.a16.size() != last) {
    acts.a16.resize(last);
    for (size_t i = 0; i < last; ++i) {
      acts.a16[i].assign(image_size(convs_[i].dims) * acts.max_batch +
                             kn::conv3x3_bf16_slack(convs_[i + 1].dims),
                         uint16_t{0});
    }
  }
  for (size_t i = 0; i < convs_.size(); ++i) {
    const ConvRelu& c = convs_[i];
    const prof::Scope timer("conv", static_cast<int>(i) + 1, " fwd");
    const float* w = ps.param(c.w);
    const float* b = ps.param(c.b);
    if (acts.piped) {
      // bf16 between layers: each layer's epilogue writes the next one's operand.
      if (i == 0) {
        kn::conv3x3_forward_u8_to_bf16(acts.a16[0].data(), obs, w, b, c.dims, batch, true, k);
      } else if (i < last) {
        kn::conv3x3_forward_bf16_to_bf16(acts.a16[i].data(), acts.a16[i - 1].data(), w, b,
                                         c.dims, batch, true, k, kn::conv_algo(p));
      } else {
        kn::conv3x3_forward_from_bf16(acts.a[i].data(), acts.a16[i - 1].data(), w, b, c.dims,
                                      batch, true, k, kn::conv_algo(p));
      }
    } else if (i == 0) {
      kn::conv3x3_forward_u8(acts.a[0].data(), obs, w, b, c.dims, batch, true, k, p);
    } else {
      kn::conv3x3_forward(acts.a[i].data(), acts.a[i - 1].data(), w, b, c.dims, batch, true, k,
                          p, kn::conv_algo(p));
    }
  }
  return acts.a.back().data();
}

void Encoder::backward(ParamStore& ps, Acts& acts, const float* d_out, const kn::Table& k) const {
  if (!acts.with_grad) throw Error("Encoder::backward: activations were built without gradients");
  const int batch = acts.batch;
  const kn::Precision p = cfg_.precision;
  const size_t last = convs_.size() - 1;
  // Layer i's pre-activation gradient lives in g[i % 2]; its input gradient goes to the other.
  auto grad = [&](size_t i) { return acts.g[i % 2].data(); };
  {
    const prof::Scope timer("relu bwd");
    kn::relu_backward(grad(last), d_out, acts.a[last].data(),
                      image_size(convs_[last].dims) * batch);
  }
  for (size_t i = last + 1; i-- > 0;) {
    const ConvRelu& c = convs_[i];
    const int layer = static_cast<int>(i) + 1;
    if (i == 0) {
      const prof::Scope timer("conv", layer, " wgrad");
      kn::conv3x3_backward_weight_u8(ps.grad(c.w), ps.grad(c.b), acts.obs, grad(0), c.dims, batch,
                                     acts.ws[0], k, p);
    } else {
      // HANDS_CONV (fp32) / HANDS_CONV_BF16 / set_conv_algo pick direct or Winograd.
      const kn::ConvAlgo algo = kn::conv_algo(p);
      {
        const prof::Scope timer("conv", layer, " wgrad");
        if (acts.piped) {
          kn::conv3x3_backward_weight_from_bf16(ps.grad(c.w), ps.grad(c.b),
                                                acts.a16[i - 1].data(), grad(i), c.dims, batch,
                                                acts.ws[i], k);
        } else {
          kn::conv3x3_backward_weight(ps.grad(c.w), ps.grad(c.b), acts.a[i - 1].data(),
                                      grad(i), c.dims, batch, acts.ws[i], k, p, algo);
        }
      }
      const size_t n = image_size(convs_[i - 1].dims) * batch;
      const float* y = acts.piped ? nullptr : acts.a[i - 1].data();
      const uint16_t* y16 = acts.piped ? acts.a16[i - 1].data() : nullptr;
      if (kn::fused_relu_backward()) {
        // The layer below's ReLU backward inside the input gradient's tasks.
        const prof::Scope timer("conv", layer, " dgrad+relu");
        kn::conv3x3_backward_input_relu(grad(i - 1), grad(i), ps.param(c.w), y, y16, c.dims,
                                        batch, acts.ws[i], k, p, algo);
        continue;
      }
      {
        const prof::Scope timer("conv", layer, " dgrad");
        kn::conv3x3_backward_input(grad(i - 1), grad(i), ps.param(c.w), c.dims, batch,
                                   acts.ws[i], k, p, algo);
      }
      const prof::Scope timer("relu bwd");
      if (y16) {
        kn::relu_backward_bf16(grad(i - 1), grad(i - 1), y16, n);
      } else {
        kn::relu_backward(grad(i - 1), grad(i - 1), y, n);
      }
    }
  }
}

// ---- Trunk ------------------------------------------------------------------------------------

Trunk::Trunk(ParamStore& ps, int in_dim, int width, kn::Precision p)
    : fc_(ps, in_dim, width, p),
      gamma_(ps.reserve(static_cast<size_t>(width))),
      beta_(ps.reserve(static_cast<size_t>(width))) {
  fc_.profile_name = "trunk linear";
}

void Trunk::init(ParamStore& ps, uint64_t seed, uint64_t stream) const {
  fc_.init(ps, 1.0f, seed, stream);
  std::fill(ps.param(gamma_), ps.param(gamma_) + width(), 1.0f);
  std::fill(ps.param(beta_), ps.param(beta_) + width(), 0.0f);
}

Trunk::Acts::Acts(const Trunk& t, int max_batch_)
    : max_batch(max_batch_),
      h(static_cast<size_t>(max_batch_) * t.width()),
      mean(static_cast<size_t>(max_batch_)),
      rstd(static_cast<size_t>(max_batch_)),
      z(static_cast<size_t>(max_batch_) * t.width()),
      dh(static_cast<size_t>(max_batch_) * t.width()),
      dn(static_cast<size_t>(max_batch_) * t.width()) {}

const float* Trunk::forward(const ParamStore& ps, Acts& acts, const float* x, int batch,
                            const kn::Table& k) const {
  check_batch(batch, acts.max_batch, "Trunk::forward");
  acts.x = x;
  acts.batch = batch;
  fc_.forward(ps, acts.h.data(), x, batch, k);
  const prof::Scope timer("trunk ln+tanh");
  kn::layernorm_forward(acts.z.data(), acts.mean.data(), acts.rstd.data(), acts.h.data(),
                        ps.param(gamma_), ps.param(beta_), batch, width());
  kn::tanh_forward(acts.z.data(), acts.z.data(), static_cast<size_t>(batch) * width());
  return acts.z.data();
}

void Trunk::backward(ParamStore& ps, Acts& acts, const float* dz, float* dx,
                     const kn::Table& k) const {
  const int batch = acts.batch;
  {
    const prof::Scope timer("trunk ln+tanh");
    kn::tanh_backward(acts.dn.data(), dz, acts.z.data(), static_cast<size_t>(batch) * width());
    kn::layernorm_backward(acts.dh.data(), ps.grad(gamma_), ps.grad(beta_), acts.dn.data(),
                           acts.h.data(), acts.mean.data(), acts.rstd.data(), ps.param(gamma_),
                           batch, width());
  }
  fc_.backward(ps, dx, acts.dh.data(), acts.x, batch, k);
}

// ---- Mlp --------------------------------------------------------------------------------------

Mlp::Mlp(ParamStore& ps, int in_dim, int hidden, int out_dim, kn::Precision p)
    : l1_(ps, in_dim, hidden, p), l2_(ps, hidden, hidden, p), l3_(ps, hidden, out_dim, p) {
  l1_.profile_name = l2_.profile_name = l3_.profile_name = "mlp linear";
}

void Mlp::init(ParamStore& ps, uint64_t seed, uint64_t stream) const {
  l1_.init(ps, 1.0f, seed, stream);
  l2_.init(ps, 1.0f, seed, stream + 1);
  l3_.init(ps, 1.0f, seed, stream + 2);
}

Mlp::Acts::Acts(const Mlp& m, int max_batch_)
    : max_batch(max_batch_),
      h1(static_cast<size_t>(max_batch_) * m.layer(0).out),
      h2(static_cast<size_t>(max_batch_) * m.layer(1).out),
      y(static_cast<size_t>(max_batch_) * m.out_dim()),
      d1(static_cast<size_t>(max_batch_) * m.layer(0).out),
      d2(static_cast<size_t>(max_batch_) * m.layer(1).out) {}

const float* Mlp::forward(const ParamStore& ps, Acts& acts, const float* x, int batch,
                          const kn::Table& k) const {
  check_batch(batch, acts.max_batch, "Mlp::forward");
  acts.x = x;
  acts.batch = batch;
  const size_t nh = static_cast<size_t>(batch) * l1_.out;
  l1_.forward(ps, acts.h1.data(), x, batch, k);
  kn::relu_forward(acts.h1.data(), acts.h1.data(), nh);
  l2_.forward(ps, acts.h2.data(), acts.h1.data(), batch, k);
  kn::relu_forward(acts.h2.data(), acts.h2.data(), nh);
  l3_.forward(ps, acts.y.data(), acts.h2.data(), batch, k);
  return acts.y.data();
}

void Mlp::backward(ParamStore& ps, Acts& acts, const float* dy, float* dx,
                   const kn::Table& k) const {
  const int batch = acts.batch;
  const size_t nh = static_cast<size_t>(batch) * l1_.out;
  l3_.backward(ps, acts.d2.data(), dy, acts.h2.data(), batch, k);
  kn::relu_backward(acts.d2.data(), acts.d2.data(), acts.h2.data(), nh);
  l2_.backward(ps, acts.d1.data(), acts.d2.data(), acts.h1.data(), batch, k);
  kn::relu_backward(acts.d1.data(), acts.d1.data(), acts.h1.data(), nh);
  l1_.backward(ps, dx, acts.d1.data(), acts.x, batch, k);
}

}  // namespace hands::learn
