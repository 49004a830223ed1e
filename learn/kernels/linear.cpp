// Threaded drivers of the Linear products. Every output element is computed by one task in a
// fixed order (rows split for y and dx, columns split for dw), so no reduction crosses threads.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <string>

#include "core/error.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::kernels {
namespace {

constexpr int kRowChunk = 32;   // rows of x per task
constexpr int kColChunk = 512;  // columns of dw per task

void check(int batch, int k, int n) {
  if (batch < 1 || k < 1 || n < 1) throw Error("linear: batch, in and out sizes must be >= 1");
}

}  // namespace

void linear_forward(float* y, const float* x, const float* w, const float* b, int batch, int k,
                    int n, const Table& kt) {
  check(batch, k, n);
  const int chunks = (batch + kRowChunk - 1) / kRowChunk;
  tbb::parallel_for(0, chunks, [&](int c) {
    const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
    kt.linear_fwd(y + static_cast<size_t>(r0) * n, x + static_cast<size_t>(r0) * k, w, b, rows,
                  k, n);
  });
}

void linear_backward(float* dx, float* dw, float* db, const float* dy, const float* x,
                     const float* w, int batch, int k, int n, const Table& kt) {
  check(batch, k, n);
  if (dx) {
    const int chunks = (batch + kRowChunk - 1) / kRowChunk;
    tbb::parallel_for(0, chunks, [&](int c) {
      const int r0 = c * kRowChunk, rows = std::min(kRowChunk, batch - r0);
      kt.linear_bwd_input(dx + static_cast<size_t>(r0) * k, dy + static_cast<size_t>(r0) * n, w,
                          rows, k, n);
    });
  }
  const int col_chunks = (k + kColChunk - 1) / kColChunk;
  tbb::parallel_for(0, col_chunks, [&](int c) {
    const int c0 = c * kColChunk;
    kt.linear_bwd_weight(dw, dy, x, batch, k, n, c0, std::min(kColChunk, k - c0));
  });
  if (db) {
    for (int r = 0; r < batch; ++r) {
      for (int j = 0; j < n; ++j) db[j] += dy[static_cast<size_t>(r) * n + j];
    }
  }
}

}  // namespace hands::kernels
