// Helpers of the threaded drivers (conv.cpp, linear.cpp): baseline code only, never included by
// the ISA translation units.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "learn/kernels/kernels.hpp"

namespace hands::kernels::detail {

// Per-thread scratch that grows to the largest request and is then reused (no steady-state
// allocation). Each (Slot, T) is its own buffer, so one task can hold several at once. Safe in
// oneTBB tasks that call no parallel code while they hold the buffer.
template <int Slot, class T>
T* thread_scratch(size_t n) {
  thread_local std::vector<T> buf;
  if (buf.size() < n) buf.resize(n);
  return buf.data();
}

// Asks for the n elements at p in L2 (software prefetch, one per cache line).
template <class T>
void prefetch_l2(const T* p, size_t n) {
  const char* c = reinterpret_cast<const char*>(p);
  for (size_t off = 0; off < n * sizeof(T); off += 64) __builtin_prefetch(c + off, 0, 1);
}

inline size_t round16(size_t x) { return (x + 15) / 16 * 16; }
inline size_t round32(size_t x) { return (x + 31) / 32 * 32; }

// wt (3, 3, Cout, Cin) = the flipped, transposed kernel of w (3, 3, Cin, Cout): the input
// gradient is the forward correlation of the padded dout with it (direct and Winograd drivers).
inline void flip_transpose_3x3(float* wt, const float* w, const Conv3x3Dims& d) {
  for (int ky = 0; ky < 3; ++ky) {
    for (int kx = 0; kx < 3; ++kx) {
      const float* src = w + static_cast<size_t>((2 - ky) * 3 + (2 - kx)) * d.cin * d.cout;
      float* dst = wt + static_cast<size_t>(ky * 3 + kx) * d.cout * d.cin;
      for (int ci = 0; ci < d.cin; ++ci) {
        for (int co = 0; co < d.cout; ++co) dst[co * d.cin + ci] = src[ci * d.cout + co];
      }
    }
  }
}

// dx (n) *= (y > 0) in place, serially (inside a task: the fused ReLU backward of
// conv3x3_backward_input_relu); y fp32, or bf16 (widened exactly: its bits in the high half).
inline void relu_mask(float* dx, const float* y, size_t n) {
  for (size_t i = 0; i < n; ++i) dx[i] = y[i] > 0.0f ? dx[i] : 0.0f;
}
inline void relu_mask(float* dx, const uint16_t* y, size_t n) {
  // bf16 > 0 as a float iff, as a 16-bit signed integer, it is > 0 (sign clear, not +0).
  for (size_t i = 0; i < n; ++i) dx[i] = static_cast<int16_t>(y[i]) > 0 ? dx[i] : 0.0f;
}
// The mask of a fused input gradient: fp32 or bf16 ReLU output, one of them non-null.
struct ReluMask {
  const float* y = nullptr;
  const uint16_t* y16 = nullptr;
  bool on() const { return y || y16; }
  // Masks din[at .. at + n) by y[at .. at + n).
  void apply(float* din, size_t at, size_t n) const {
    if (y) {
      relu_mask(din + at, y + at, n);
    } else if (y16) {
      relu_mask(din + at, y16 + at, n);
    }
  }
};

// The Winograd drivers (winograd.cpp) behind conv3x3_forward / _backward_input /
// _backward_weight when uses_winograd(a, d, p); the caller has checked batch and dims.
void winograd_forward(float* out, const float* in, const float* w, const float* bias,
                      const Conv3x3Dims& d, int batch, bool relu, const Table& k, ConvAlgo a);
void winograd_backward_input(float* din, const float* dout, const float* w, const Conv3x3Dims& d,
                             int batch, ConvWorkspace& ws, const Table& k, ConvAlgo a,
                             const ReluMask& mask = {});
void winograd_backward_weight(float* dw, float* db, const float* in, const float* dout,
                              const Conv3x3Dims& d, int batch, ConvWorkspace& ws, const Table& k,
                              ConvAlgo a);

// The bf16 Winograd drivers (forward and input gradient; uses_winograd(a, d, bf16, op)): the
// input is fp32 (in32) or bf16 (in16) and the output fp32 (out32) or bf16 (out16), one of each
// non-null. Throw hands::Error if `k` has no wino*_fwd_bf16 entry.
void winograd_forward_bf16(float* out32, uint16_t* out16, const float* in32, const uint16_t* in16,
                           const float* w, const float* bias, const Conv3x3Dims& d, int batch,
                           bool relu, const Table& k, ConvAlgo a);
void winograd_backward_input_bf16(float* din, const float* dout, const float* w,
                                  const Conv3x3Dims& d, int batch, ConvWorkspace& ws,
                                  const Table& k, ConvAlgo a, const ReluMask& mask = {});

// Throws hands::Error naming `what` and the table unless `k` has every bf16 entry.
void require_bf16(const Table& k, const char* what);

// Every bf16 product of `t` against `want` on small fixed inputs (dispatch.cpp runs it on the
// AMX table before using it). Both round the same operands, so they differ by fp32 summation
// order only (~1e-6 relative); an indexing or tiling bug is off by O(1). Returns "" or what
// failed.
std::string bf16_self_check(const Table& t, const Table& want);

}  // namespace hands::kernels::detail
