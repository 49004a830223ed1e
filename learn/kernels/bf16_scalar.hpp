// Scalar bf16 arithmetic of the reference twins (resnet_reference.cpp, winograd.cpp): software
// rounding and one VDPBF16PS lane's order per pair. Baseline code only: never included by the
// ISA translation units.
#pragma once
#include <cstdint>
#include <cstring>

namespace hands::kernels::bf16s {

// Round to nearest even on the bits; zero and subnormal inputs give a signed zero and NaNs stay
// (quiet) NaNs, as VCVTNEPS2BF16.
inline uint16_t bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  if ((u & 0x7F800000u) == 0) return static_cast<uint16_t>((u >> 16) & 0x8000u);
  if ((u & 0x7F800000u) == 0x7F800000u && (u & 0x7FFFFFu)) return static_cast<uint16_t>((u >> 16) | 0x40u);
  u += 0x7FFFu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

// The float whose high half is the low 16 bits of h.
inline float value(uint32_t h) {
  const uint32_t u = (h & 0xFFFFu) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// acc + the pair products (hi first, then lo, as the SDM's VDPBF16PS); each product of two
// bf16 is exact in fp32, so each step rounds once.
inline float dp_pair(float acc, uint32_t a, uint32_t b) {
  acc += value(a >> 16) * value(b >> 16);
  acc += value(a) * value(b);
  return acc;
}

}  // namespace hands::kernels::bf16s
