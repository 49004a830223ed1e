// Shared helpers for the learner tests: random buffers and the ISAs this machine can run.
#pragma once
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::test {

inline std::vector<float> random_vec(size_t n, uint64_t stream, float scale = 1.0f) {
  Rng rng(1234, stream);
  std::vector<float> v(n);
  for (float& x : v) x = scale * (2.0f * rng.uniform() - 1.0f);
  return v;
}

inline std::vector<uint8_t> random_u8(size_t n, uint64_t stream) {
  Rng rng(99, stream);
  std::vector<uint8_t> v(n);
  for (uint8_t& x : v) x = static_cast<uint8_t>(rng.below(256));
  return v;
}

// The SIMD kernel sets this CPU supports (never the reference).
inline std::vector<kernels::Isa> simd_isas() {
  std::vector<kernels::Isa> out;
  for (kernels::Isa isa : {kernels::Isa::avx2, kernels::Isa::avx512}) {
    if (kernels::isa_supported(isa)) out.push_back(isa);
  }
  return out;
}

// Limits oneTBB to n threads for its lifetime (hands::ThreadLimit, which tests/core checks).
class Threads {
 public:
  explicit Threads(int n) : limit_(n) {}

 private:
  ThreadLimit limit_;
};

// Max |a - b| / (atol + rtol |b|) over the arrays: <= 1 passes.
inline double max_err(const std::vector<float>& a, const std::vector<float>& b, double atol,
                      double rtol) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) {
    const double e = std::fabs(static_cast<double>(a[i]) - b[i]) / (atol + rtol * std::fabs(b[i]));
    if (!(e <= worst)) worst = e;  // also catches NaN
  }
  return worst;
}

}  // namespace hands::test
