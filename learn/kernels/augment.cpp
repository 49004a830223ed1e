// Random-shift augmentation (fused gather + replicate pad + crop + layout change) and
// counter-based Gaussian sampling.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::kernels {

void random_shift_u8(uint8_t* out, const uint8_t* const* frames, const int* shifts, int batch,
                     int frames_per_sample, int h, int w, int pad) {
  if (batch < 1 || frames_per_sample < 1 || h < 1 || w < 1 || pad < 0) {
    throw Error("random_shift_u8: bad shape");
  }
  const int f = frames_per_sample, c = 3 * f;
  const size_t plane = static_cast<size_t>(h) * w;
  for (int b = 0; b < 2 * batch; ++b) {
    if (shifts[b] < 0 || shifts[b] > 2 * pad) {
      throw Error("random_shift_u8: shift outside [0, 2 * pad]");
    }
  }
  tbb::parallel_for(0, batch, [&](int b) {
    const int dx = shifts[2 * b], dy = shifts[2 * b + 1];
    uint8_t* o = out + static_cast<size_t>(b) * plane * c;
    for (int y = 0; y < h; ++y) {
      const int sy = std::clamp(y + dy - pad, 0, h - 1);
      uint8_t* orow = o + static_cast<size_t>(y) * w * c;
      for (int fi = 0; fi < f; ++fi) {
        const uint8_t* frame = frames[static_cast<size_t>(b) * f + fi];
        for (int ch = 0; ch < 3; ++ch) {
          const uint8_t* src = frame + ch * plane + static_cast<size_t>(sy) * w;
          uint8_t* dst = orow + 3 * fi + ch;
          // Left replicated border, the shifted interior, the right replicated border.
          const int x_lo = std::clamp(pad - dx, 0, w), x_hi = std::clamp(w + pad - dx, 0, w);
          for (int x = 0; x < x_lo; ++x) dst[x * c] = src[0];
          for (int x = x_lo; x < x_hi; ++x) dst[x * c] = src[x + dx - pad];
          for (int x = x_hi; x < w; ++x) dst[x * c] = src[w - 1];
        }
      }
    }
  });
}

void draw_shifts(int* shifts, int batch, int pad, uint64_t seed, uint64_t stream,
                 uint64_t counter) {
  const uint32_t n = static_cast<uint32_t>(2 * pad + 1);
  for (int b = 0; b < batch; ++b) {
    const uint64_t ctr = counter + static_cast<uint64_t>(b);
    const auto r = philox4x32({static_cast<uint32_t>(ctr), static_cast<uint32_t>(ctr >> 32),
                               static_cast<uint32_t>(stream), static_cast<uint32_t>(stream >> 32)},
                              {static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32)});
    shifts[2 * b] = static_cast<int>((uint64_t{r[0]} * n) >> 32);
    shifts[2 * b + 1] = static_cast<int>((uint64_t{r[1]} * n) >> 32);
  }
}

void normal_fill(float* out, size_t n, uint64_t seed, uint64_t stream, uint64_t counter) {
  const std::array<uint32_t, 2> key{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32)};
  for (size_t j = 0; 2 * j < n; ++j) {
    const uint64_t ctr = counter + j;
    const auto r = philox4x32({static_cast<uint32_t>(ctr), static_cast<uint32_t>(ctr >> 32),
                               static_cast<uint32_t>(stream), static_cast<uint32_t>(stream >> 32)},
                              key);
    // Box-Muller on two 53-bit uniforms built from the block's four words.
    const double u1 =
        1.0 - static_cast<double>((uint64_t{r[0] >> 5} << 26) | (r[1] >> 6)) * 0x1p-53;  // (0, 1]
    const double u2 = static_cast<double>((uint64_t{r[2] >> 5} << 26) | (r[3] >> 6)) * 0x1p-53;
    const double rad = std::sqrt(-2.0 * std::log(u1)), ang = 6.283185307179586 * u2;
    out[2 * j] = static_cast<float>(rad * std::cos(ang));
    if (2 * j + 1 < n) out[2 * j + 1] = static_cast<float>(rad * std::sin(ang));
  }
}

void policy_sample(float* a, const float* mu, float sigma, float clip, size_t n, uint64_t seed,
                   uint64_t stream, uint64_t counter) {
  normal_fill(a, n, seed, stream, counter);
  constexpr float kEdge = 1.0f - 1e-6f;
  for (size_t i = 0; i < n; ++i) {
    float e = sigma * a[i];
    if (clip > 0.0f) e = std::clamp(e, -clip, clip);
    a[i] = std::clamp(mu[i] + e, -kEdge, kEdge);
  }
}

}  // namespace hands::kernels
