// Parameters, gradients and Adam moments in one layout: four flat buffers of equal size, carved
// by offsets at build time, so zeroing gradients, Adam and soft target updates are flat loops.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "learn/kernels/kernels.hpp"

namespace hands::learn {

class ParamStore {
 public:
  // Reserves n floats (rounded up to 16 for alignment of the next block) and returns their
  // offset. Only before finalize().
  size_t reserve(size_t n);
  // Allocates the four buffers, zeroed. Layers initialise their parameters afterwards.
  void finalize();
  bool finalized() const { return finalized_; }

  size_t size() const { return size_; }
  float* param(size_t off) { return p_.data() + off; }
  const float* param(size_t off) const { return p_.data() + off; }
  float* grad(size_t off) { return g_.data() + off; }
  const float* grad(size_t off) const { return g_.data() + off; }
  float* params() { return p_.data(); }    // (size)
  float* grads() { return g_.data(); }     // (size)
  float* adam_m() { return m_.data(); }    // (size)
  float* adam_v() { return v_.data(); }    // (size)
  const float* params() const { return p_.data(); }

  void zero_grad();
  // One Adam step over every parameter; counts steps from 1.
  void adam_step(const kernels::AdamConfig& cfg, const kernels::Table& k = kernels::table());
  int64_t step() const { return step_; }
  void set_step(int64_t s) { step_ = s; }
  // p = tau * src.p + (1 - tau) * p (target networks); src must have the same layout.
  void soft_update_from(const ParamStore& src, float tau);
  // p = src.p.
  void copy_params_from(const ParamStore& src);

 private:
  std::vector<float> p_, g_, m_, v_;
  size_t size_ = 0;
  int64_t step_ = 0;
  bool finalized_ = false;
};

}  // namespace hands::learn
