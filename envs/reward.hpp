// The two shaping helpers of Meta-World v2's dense rewards (FACTS.md section 3).
#pragma once
#include <algorithm>
#include <array>
#include <cmath>

namespace hands::envs {

// 1 inside [lo, hi]; outside, 1 / ((3 d / margin)^2 + 1) of the distance d to the bound, which
// is 0.1 at one margin away ("long tail").
inline double tolerance(double x, double lo, double hi, double margin) {
  if (x >= lo && x <= hi) return 1.0;
  if (margin <= 0) return 0.0;
  const double d = (x < lo ? lo - x : x - hi) / margin;
  return 1.0 / (9.0 * d * d + 1.0);
}

// Hamacher product: a t-norm that is 1 only if both are 1 and 0 if either is 0.
inline double hamacher(double a, double b) {
  const double denom = a + b - a * b;
  return denom > 0 ? std::clamp(a * b / denom, 0.0, 1.0) : 0.0;
}

inline double distance(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// A proportional move of the tool towards a target, in action units (one unit = 1 cm of mocap
// travel per env step), clipped to [-1, 1].
inline void move_towards(float* action, const std::array<double, 3>& from,
                         const std::array<double, 3>& to, double gain = 25.0) {
  for (int i = 0; i < 3; ++i) {
    action[i] = static_cast<float>(std::clamp(gain * (to[i] - from[i]), -1.0, 1.0));
  }
}

}  // namespace hands::envs
