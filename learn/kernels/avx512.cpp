// AVX-512F microkernels (compiled with -mavx512f -mfma; see learn/CMakeLists.txt).
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

#include "learn/kernels/avx512_traits.hpp"
#include "learn/kernels/simd_impl.hpp"
#include "learn/kernels/winograd_impl.hpp"

namespace hands::kernels {
namespace {

void conv3x3_fwd_f32_avx512_oc32(float* out, const float* in, const float* w, const float* bias,
                                 const Conv3x3Dims& d, int oy0, int oy1, bool relu) {
  conv3x3_fwd_impl<Avx512>(out, in, w, bias, d, oy0, oy1, relu);
}
void conv3x3_wgrad_f32_avx512_oc32(float* dw, float* db, const float* in, const float* dout,
                                   const Conv3x3Dims& d) {
  conv3x3_wgrad_impl<Avx512>(dw, db, in, dout, d);
}
void adam_f32_avx512(float* p, float* m, float* v, const float* g, size_t n, const AdamStep& s) {
  adam_impl<Avx512>(p, m, v, g, n, s);
}
void linear_fwd_f32_avx512_4x4(float* y, const float* x, const float* w, const float* b, int rows,
                               int k, int n) {
  linear_fwd_impl<Avx512>(y, x, w, b, rows, k, n);
}
void linear_bwd_input_f32_avx512_4x64(float* dx, const float* dy, const float* w, int rows, int k,
                                      int n) {
  linear_bwd_input_impl<Avx512>(dx, dy, w, rows, k, n);
}
void linear_bwd_weight_f32_avx512_4x64(float* dw, const float* dy, const float* x, int rows, int k,
                                       int n, int col0, int cols) {
  linear_bwd_weight_impl<Avx512>(dw, dy, x, rows, k, n, col0, cols);
}
void u8_to_centered_avx512(float* out, const uint8_t* in, size_t n) {
  u8_to_centered_impl<Avx512>(out, in, n);
}
double fma_peak_avx512_24chains(int64_t iters) { return fma_peak_impl<Avx512, 24>(iters); }

void wino2_fwd_f32_avx512(float* out, const float* in, const float* u, const float* bias,
                      const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch) {
  wino_fwd_impl<Avx512, WinoF2<Avx512>>(out, in, u, bias, d, pad, ty0, ty1, relu, scratch);
}
void wino4_fwd_f32_avx512(float* out, const float* in, const float* u, const float* bias,
                      const Conv3x3Dims& d, int pad, int ty0, int ty1, bool relu, float* scratch) {
  wino_fwd_impl<Avx512, WinoF4<Avx512>>(out, in, u, bias, d, pad, ty0, ty1, relu, scratch);
}
void wino2_wgrad_f32_avx512(float* s, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d, float* scratch) {
  wino_wgrad_impl<Avx512, WinoF2<Avx512>>(s, db, in, dout, d, scratch);
}
void wino4_wgrad_f32_avx512(float* s, float* db, const float* in, const float* dout,
                        const Conv3x3Dims& d, float* scratch) {
  wino_wgrad_impl<Avx512, WinoF4<Avx512>>(s, db, in, dout, d, scratch);
}

}  // namespace

void fill_avx512_table(Table& t) {
  t.isa = Isa::avx512;
  t.name = "avx512";
  t.conv3x3_fwd = conv3x3_fwd_f32_avx512_oc32;
  t.conv3x3_wgrad = conv3x3_wgrad_f32_avx512_oc32;
  t.adam = adam_f32_avx512;
  t.linear_fwd = linear_fwd_f32_avx512_4x4;
  t.linear_bwd_input = linear_bwd_input_f32_avx512_4x64;
  t.linear_bwd_weight = linear_bwd_weight_f32_avx512_4x64;
  t.u8_to_centered = u8_to_centered_avx512;
  t.fma_peak = fma_peak_avx512_24chains;
  t.wino2_fwd = wino2_fwd_f32_avx512;
  t.wino4_fwd = wino4_fwd_f32_avx512;
  t.wino2_wgrad = wino2_wgrad_f32_avx512;
  t.wino4_wgrad = wino4_wgrad_f32_avx512;
}

}  // namespace hands::kernels
