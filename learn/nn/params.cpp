#include "learn/nn/params.hpp"

#include <algorithm>

#include "core/error.hpp"

namespace hands::learn {

size_t ParamStore::reserve(size_t n) {
  if (finalized_) throw Error("ParamStore::reserve after finalize");
  const size_t off = size_;
  size_ += (n + 15) / 16 * 16;
  return off;
}

void ParamStore::finalize() {
  if (finalized_) throw Error("ParamStore::finalize called twice");
  p_.assign(size_, 0.0f);
  g_.assign(size_, 0.0f);
  m_.assign(size_, 0.0f);
  v_.assign(size_, 0.0f);
  finalized_ = true;
}

void ParamStore::zero_grad() { std::fill(g_.begin(), g_.end(), 0.0f); }

void ParamStore::adam_step(const kernels::AdamConfig& cfg, const kernels::Table& k) {
  ++step_;
  kernels::adam_step(p_.data(), m_.data(), v_.data(), g_.data(), size_, cfg, step_, k);
}

void ParamStore::soft_update_from(const ParamStore& src, float tau) {
  if (src.size_ != size_) throw Error("ParamStore::soft_update_from: layouts differ");
  for (size_t i = 0; i < size_; ++i) p_[i] = tau * src.p_[i] + (1.0f - tau) * p_[i];
}

void ParamStore::copy_params_from(const ParamStore& src) {
  if (src.size_ != size_) throw Error("ParamStore::copy_params_from: layouts differ");
  p_ = src.p_;
}

}  // namespace hands::learn
