// Threaded drivers of the Linear products. Every output element is computed by one task in a
// fixed order (rows split for y and dx, columns split for dw), so no reduction crosses threads.
// bf16: the weight is converted (forward) or packed into pairs (input gradient) once per call;
// x is converted per (row chunk, k block) in the forward and packed per column chunk for dw;
// dy is converted per row chunk (dx) and transposed once per call (dw).
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>
#include <string>

#include "core/error.hpp"
#include "learn/kernels/driver_util.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/kernels/profile.hpp"

namespace hands::kernels {
namespace {

constexpr int kRowChunk = 32;   // rows of x per task
constexpr int kColChunk = 512;  // columns of dw per task

// profile.hpp cpu sections: bf16 conversion / packing of weights and of activations.
constexpr const char* kProfWeights = "bf16 convert weights";
constexpr const char* kProfActs = "bf16 convert activations";

constexpr int kBlockK = 2048;    // bf16 forward: k block of x converted at once (a multiple of 32)

void check(int batch, int k, int n) {
  if (batch < 1 || k < 1 || n < 1) throw Error("linear: batch, in and out sizes must be >= 1");
}

using detail::round16;
using detail::round32;

// Call-level buffers (the converted weight, transposed dy) live in the calling thread's scratch,
// slots apart from the per-task ones (0, 1), so steady-state calls allocate nothing: a fresh
// multi-megabyte allocation per call costs page faults every call. The callers write every
// element they read. (A task body never calls these drivers, so no slot is reused while held.)
template <int Slot, class T>
T* call_buffer(size_t n) {
  return detail::thread_scratch<Slot, T>(n);
}

void linear_forward_bf16(float* y, const float* x, const float* w, const float* b, int batch,
                         int k, int n, const Table& kt) {
  // w (R16(n), R32(k)) bf16, zero-padded.
  const size_t ldw = round32(static_cast<size_t>(k)), wrows = round16(static_cast<size_t>(n));
  uint16_t* const wb = call_buffer<10, uint16_t>(wrows * ldw);
  tbb::parallel_for(0, static_cast<int>(wrows), [&](int j) {
    const profile::Scope timer(kProfWeights, true);
    uint16_t* dst = wb + j * ldw;
    if (j < n) {
      kt.to_bf16(dst, w + static_cast<size_t>(j) * k, static_cast<size_t>(k));
      std::fill(dst + k, dst + ldw, uint16_t{0});
    } else {
      std::fill(dst, dst + ldw, uint16_t{0});
    }
  });
  const int chunks = (batch + kRowChunk - 1) / kRowChunk;
  tbb::parallel_for(0, chunks, [&](int c) {
    const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
    float* yc = y + static_cast<size_t>(r0) * n;
    for (int r = 0; r < rows; ++r) {
      for (int j = 0; j < n; ++j) yc[static_cast<size_t>(r) * n + j] = b ? b[j] : 0.0f;
    }
    // x block (kRowChunk, kBlockK) bf16; rows past `rows` stay zero.
    uint16_t* xb = detail::thread_scratch<0, uint16_t>(static_cast<size_t>(kRowChunk) * kBlockK);
    std::memset(xb + static_cast<size_t>(rows) * kBlockK, 0,
                sizeof(uint16_t) * (kRowChunk - rows) * kBlockK);
    for (int k0 = 0; k0 < k; k0 += kBlockK) {
      const int kk = std::min(kBlockK, k - k0), kkp = static_cast<int>(round32(static_cast<size_t>(kk)));
      {
        const profile::Scope timer(kProfActs, true);
        for (int r = 0; r < rows; ++r) {
          uint16_t* dst = xb + static_cast<size_t>(r) * kBlockK;
          kt.to_bf16(dst, x + static_cast<size_t>(r0 + r) * k + k0, static_cast<size_t>(kk));
          std::fill(dst + kk, dst + kkp, uint16_t{0});
        }
      }
      kt.linear_fwd_bf16(yc, xb, kBlockK, wb + k0, static_cast<int>(ldw), rows, kkp, n);
    }
  });
}

void linear_backward_bf16(float* dx, float* dw, const float* dy, const float* x, const float* w,
                          int batch, int k, int n, const Table& kt) {
  if (dx) {
    // wp pairs (R32(n) / 2, R16(k)): rows 2t, 2t + 1 of w interleaved, zero-padded.
    const size_t np = round32(static_cast<size_t>(n)), ldw = round16(static_cast<size_t>(k));
    uint32_t* const wp = call_buffer<11, uint32_t>(np / 2 * ldw);
    tbb::parallel_for(0, static_cast<int>(np / 2), [&](int t) {
      const profile::Scope timer(kProfWeights, true);
      uint32_t* dst = wp + t * ldw;
      if (2 * t < n) {
        const float* lo = w + static_cast<size_t>(2 * t) * k;
        kt.pack_pairs(dst, lo, 2 * t + 1 < n ? lo + k : nullptr, static_cast<size_t>(k));
        std::fill(dst + k, dst + ldw, 0u);
      } else {
        std::fill(dst, dst + ldw, 0u);
      }
    });
    const int chunks = (batch + kRowChunk - 1) / kRowChunk;
    tbb::parallel_for(0, chunks, [&](int c) {
      const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
      // dy rows (kRowChunk, R32(n)) bf16, zero-padded.
      uint16_t* dyb = detail::thread_scratch<0, uint16_t>(kRowChunk * np);
      {
        const profile::Scope timer(kProfActs, true);
        std::memset(dyb, 0, sizeof(uint16_t) * kRowChunk * np);
        for (int r = 0; r < rows; ++r) {
          kt.to_bf16(dyb + r * np, dy + static_cast<size_t>(r0 + r) * n, static_cast<size_t>(n));
        }
      }
      kt.linear_bwd_input_bf16(dx + static_cast<size_t>(r0) * k, dyb, static_cast<int>(np),
                               wp, static_cast<int>(ldw), rows, k, static_cast<int>(np));
    });
  }
  // dyt (R16(n), R32(batch)) bf16: dy transposed, zero-padded.
  const size_t ldt = round32(static_cast<size_t>(batch)), trows = round16(static_cast<size_t>(n));
  uint16_t* const dyt = call_buffer<12, uint16_t>(trows * ldt);
  tbb::parallel_for(0, static_cast<int>(trows), [&](int j) {
    const profile::Scope timer(kProfActs, true);
    float* col = detail::thread_scratch<0, float>(ldt);
    for (size_t r = 0; r < ldt; ++r) {
      col[r] = j < n && r < static_cast<size_t>(batch) ? dy[r * n + j] : 0.0f;
    }
    kt.to_bf16(dyt + j * ldt, col, ldt);
  });
  // Per column chunk: x's column slice as row pairs (R32(batch) / 2, kColChunk), zero-padded.
  const int col_chunks = (k + kColChunk - 1) / kColChunk;
  tbb::parallel_for(0, col_chunks, [&](int c) {
    const int c0 = c * kColChunk, cols = std::min(kColChunk, k - c0);
    uint32_t* xp = detail::thread_scratch<1, uint32_t>(ldt / 2 * kColChunk);
    {
      const profile::Scope timer(kProfActs, true);
      for (size_t t = 0; t < ldt / 2; ++t) {
        uint32_t* dst = xp + t * kColChunk;
        if (2 * t < static_cast<size_t>(batch)) {
          const float* lo = x + 2 * t * k + c0;
          kt.pack_pairs(dst, lo, 2 * t + 1 < static_cast<size_t>(batch) ? lo + k : nullptr,
                        static_cast<size_t>(cols));
          std::fill(dst + cols, dst + kColChunk, 0u);
        } else {
          std::fill(dst, dst + kColChunk, 0u);
        }
      }
    }
    kt.linear_bwd_weight_bf16(dw + c0, k, dyt, static_cast<int>(ldt), xp, kColChunk,
                              static_cast<int>(ldt), n, cols);
  });
}

}  // namespace

void linear_forward(float* y, const float* x, const float* w, const float* b, int batch, int k,
                    int n, const Table& kt, Precision p) {
  check(batch, k, n);
  if (p == Precision::bf16) {
    detail::require_bf16(kt, "linear_forward");
    linear_forward_bf16(y, x, w, b, batch, k, n, kt);
    return;
  }
  const int chunks = (batch + kRowChunk - 1) / kRowChunk;
  tbb::parallel_for(0, chunks, [&](int c) {
    const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
    kt.linear_fwd(y + static_cast<size_t>(r0) * n, x + static_cast<size_t>(r0) * k, w, b, rows,
                  k, n);
  });
}

void linear_backward(float* dx, float* dw, float* db, const float* dy, const float* x,
                     const float* w, int batch, int k, int n, const Table& kt, Precision p) {
  check(batch, k, n);
  if (p == Precision::bf16) {
    detail::require_bf16(kt, "linear_backward");
    linear_backward_bf16(dx, dw, dy, x, w, batch, k, n, kt);
  } else if (dx) {
    const int chunks = (batch + kRowChunk - 1) / kRowChunk;
    tbb::parallel_for(0, chunks, [&](int c) {
      const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
      kt.linear_bwd_input(dx + static_cast<size_t>(r0) * k, dy + static_cast<size_t>(r0) * n, w,
                          rows, k, n);
    });
  }
  if (p == Precision::fp32) {
    const int col_chunks = (k + kColChunk - 1) / kColChunk;
    tbb::parallel_for(0, col_chunks, [&](int c) {
      const int c0 = c * kColChunk;
      kt.linear_bwd_weight(dw, dy, x, batch, k, n, c0, std::min(kColChunk, k - c0));
    });
  }
  if (db) {
    for (int r = 0; r < batch; ++r) {
      for (int j = 0; j < n; ++j) db[j] += dy[static_cast<size_t>(r) * n + j];
    }
  }
}

}  // namespace hands::kernels
