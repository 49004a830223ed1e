#include "envs/tasks/cube_textures.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "core/error.hpp"
#include "core/rng.hpp"

namespace hands::envs {

namespace {

using Rgb = std::array<double, 3>;

Rgb mix(const Rgb& a, const Rgb& b, double t) {
  t = std::clamp(t, 0.0, 1.0);
  return {a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t};
}

// Smooth value noise on a lattice of `cells` per side, from a fixed table of random values.
struct ValueNoise {
  static constexpr int kN = 64;
  std::array<double, kN * kN> v{};
  explicit ValueNoise(Rng& rng) {
    for (double& x : v) x = rng.uniform_double();
  }
  double at(double x, double y) const {
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const double fx = x - x0, fy = y - y0;
    auto g = [&](int i, int j) { return v[((j % kN + kN) % kN) * kN + ((i % kN + kN) % kN)]; };
    const double sx = fx * fx * (3 - 2 * fx), sy = fy * fy * (3 - 2 * fy);
    const double a = g(x0, y0) + (g(x0 + 1, y0) - g(x0, y0)) * sx;
    const double b = g(x0, y0 + 1) + (g(x0 + 1, y0 + 1) - g(x0, y0 + 1)) * sx;
    return a + (b - a) * sy;
  }
  double fractal(double x, double y) const {
    return 0.5 * at(x, y) + 0.3 * at(2 * x + 17, 2 * y + 5) + 0.2 * at(4 * x + 3, 4 * y + 29);
  }
};

// The fractional part, in [0, 1) also for negative x (std::fmod keeps the sign).
double frac(double x) { return x - std::floor(x); }

Rgb random_colour(Rng& rng) { return {rng.uniform_double(), rng.uniform_double(), rng.uniform_double()}; }

// Texture k's colour at (u, v) in [0, 1)^2.
Rgb texel(int family, const Rgb& c1, const Rgb& c2, double scale, double angle, const ValueNoise& noise,
          double u, double v) {
  const double ru = std::cos(angle) * u + std::sin(angle) * v, rv = -std::sin(angle) * u + std::cos(angle) * v;
  switch (family) {
    case 0: {  // wood: rings of a distorted distance field
      const double r = std::hypot(u - 0.3, (v - 1.7) * 0.15) * scale * 3 + 2.0 * noise.fractal(u * 6, v * 30);
      return mix(c1, c2, 0.5 + 0.5 * std::sin(r * 2 * M_PI));
    }
    case 1:  // stripes
      return frac(ru * scale) < 0.5 ? c1 : c2;
    case 2: {  // checks
      const long a = std::lround(std::floor(ru * scale)), b = std::lround(std::floor(rv * scale));
      return ((a + b) % 2 + 2) % 2 == 0 ? c1 : c2;
    }
    case 3:  // noise
      return mix(c1, c2, 1.6 * noise.fractal(u * scale * 2, v * scale * 2) - 0.3);
    case 4: {  // blobs ("floral"): thresholded low-frequency noise with dark outlines
      const double n = noise.fractal(u * scale, v * scale);
      if (std::abs(n - 0.55) < 0.02) return {0.1, 0.1, 0.1};
      return n > 0.55 ? c1 : c2;
    }
    case 5: {  // dots on a grid
      const double fu = frac(ru * scale) - 0.5, fv = frac(rv * scale) - 0.5;
      return std::hypot(fu, fv) < 0.28 ? c1 : c2;
    }
    default:  // waves
      return mix(c1, c2, 0.5 + 0.5 * std::sin(2 * M_PI * (ru * scale + 0.15 * std::sin(2 * M_PI * rv * 3))));
  }
}

}  // namespace

int table_texture_family(int k) { return (k - 1) % 7; }

void write_table_textures(mjModel* m) {
  for (int k = 0; k <= kNumTableTextures; ++k) {
    const std::string name = "table_tex" + std::to_string(k);
    const int id = mj_name2id(m, mjOBJ_TEXTURE, name.c_str());
    if (id < 0) throw Error("cube-grasp model has no texture '" + name + "'");
    if (m->tex_type[id] != mjTEXTURE_2D) throw Error(name + " is not a 2D texture");
    const int w = m->tex_width[id], h = m->tex_height[id];
    mjtByte* rgb = m->tex_rgb + m->tex_adr[id];
    // A stream per texture: texture k is the same whatever else changes.
    Rng rng(static_cast<uint64_t>(k), 0x5445585455524500ull);  // "TEXTURE"
    const ValueNoise noise(rng);
    int family;
    Rgb c1, c2;
    double scale, angle;
    if (k == 0) {  // the default: light wood around table.png's mean colour
      family = 0;
      c1 = {0.88, 0.78, 0.65};
      c2 = {0.74, 0.62, 0.48};
      scale = 2.0;
      angle = 0;
    } else {
      family = table_texture_family(k);
      c1 = random_colour(rng);
      c2 = random_colour(rng);
      // Keep the two colours apart so the pattern shows.
      if (std::abs(c1[0] + c1[1] + c1[2] - c2[0] - c2[1] - c2[2]) < 0.6) {
        for (double& x : c2) x = 1.0 - x;
      }
      scale = 3.0 + 9.0 * rng.uniform_double();
      angle = M_PI * rng.uniform_double();
    }
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const Rgb c = texel(family, c1, c2, scale, angle, noise, (x + 0.5) / w, (y + 0.5) / h);
        for (int ch = 0; ch < 3; ++ch) {
          rgb[3 * (y * w + x) + ch] = static_cast<mjtByte>(std::lround(255.0 * std::clamp(c[ch], 0.0, 1.0)));
        }
      }
    }
  }
}

}  // namespace hands::envs
