// Scalar reference twins of the ResNet microkernels (resnet_table.hpp): straightforward loops in
// the same summation order per output element as the SIMD tiles (the weight gradient sums
// pixels in order; the forward and input gradient sum taps in (ky, kx, channel) order), and of
// the bf16 entries (the same operand formats, each pair summed as one VDPBF16PS lane).
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "learn/kernels/bf16_scalar.hpp"
#include "learn/kernels/resnet_table.hpp"

namespace hands::kernels {
namespace {

void conv_fwd_ref(float* out, const float* inp, const int64_t* offs, const float* w,
                  const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  const size_t cin = static_cast<size_t>(d.cin), cout = static_cast<size_t>(d.cout);
  for (int64_t q = q0; q < q1; ++q) {
    for (int co = co0; co < co1; ++co) {
      float acc = 0.0f;
      for (int ky = 0; ky < d.k; ++ky) {
        for (int kx = 0; kx < d.k; ++kx) {
          const float* x = inp + offs[q] + (static_cast<size_t>(ky) * d.iwp + kx) * cin;
          const float* wk = w + (static_cast<size_t>(ky) * d.k + kx) * cin * cout + co;
          for (size_t ci = 0; ci < cin; ++ci) acc += x[ci] * wk[ci * cout];
        }
      }
      out[static_cast<size_t>(q) * cout + co] = acc;
    }
  }
}

void conv_bwd_input_ref(float* dinp, const float* dout, const int64_t* offs, const float* wt,
                        const ConvDims& d, int64_t q0, int64_t q1, int ci0, int ci1) {
  const size_t cin = static_cast<size_t>(d.cin), cout = static_cast<size_t>(d.cout);
  for (int64_t q = q0; q < q1; ++q) {
    const float* g = dout + static_cast<size_t>(q) * cout;
    for (int ky = 0; ky < d.k; ++ky) {
      for (int kx = 0; kx < d.k; ++kx) {
        float* dst = dinp + offs[q] + (static_cast<size_t>(ky) * d.iwp + kx) * cin;
        const float* wk = wt + (static_cast<size_t>(ky) * d.k + kx) * cout * cin;
        for (int ci = ci0; ci < ci1; ++ci) {
          float acc = 0.0f;
          for (size_t co = 0; co < cout; ++co) acc += g[co] * wk[co * cin + static_cast<size_t>(ci)];
          dst[ci] += acc;
        }
      }
    }
  }
}

void conv_wgrad_ref(float* dw, const float* inp, const int64_t* offs, const float* dout,
                    const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  for (int ky = 0; ky < d.k; ++ky) {
    for (int j = 0; j < run; ++j) {
      for (int co = co0; co < co1; ++co) {
        float& acc = dw[(static_cast<size_t>(ky) * run + j) * cout + co];
        for (int64_t q = q0; q < q1; ++q) {
          acc += inp[offs[q] + ky * rs + j] * dout[static_cast<size_t>(q) * cout + co];
        }
      }
    }
  }
}

// ---- bf16 twins: software rounding, one VDPBF16PS lane's order per pair (bf16_scalar.hpp) ---

using bf16s::dp_pair;
inline uint16_t bf16_bits(float f) { return bf16s::bits(f); }

uint32_t pair_at(const uint16_t* p) { return p[0] | static_cast<uint32_t>(p[1]) << 16; }

void to_bf16_ref(uint16_t* dst, const float* src, size_t n) {
  for (size_t i = 0; i < n; ++i) dst[i] = bf16_bits(src[i]);
}

void pack_pairs_ref(uint32_t* dst, const float* lo, const float* hi, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    dst[i] = bf16_bits(lo[i]) | static_cast<uint32_t>(hi ? bf16_bits(hi[i]) : 0u) << 16;
  }
}

void conv_fwd_bf16_ref(float* out, const uint16_t* inp, const int64_t* offs, const uint32_t* wp,
                       const ConvDims& d, int64_t q0, int64_t q1, int co0, int co1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int kp = (d.k * d.cin + 1) / 2;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  for (int64_t q = q0; q < q1; ++q) {
    for (int co = co0; co < co1; ++co) {
      float acc = 0.0f;
      for (int ky = 0; ky < d.k; ++ky) {
        const uint16_t* x = inp + offs[q] + ky * rs;
        const uint32_t* wk = wp + static_cast<size_t>(ky) * kp * cout + co;
        for (int t = 0; t < kp; ++t) acc = dp_pair(acc, pair_at(x + 2 * t), wk[t * cout]);
      }
      out[static_cast<size_t>(q) * cout + co] = acc;
    }
  }
}

void conv_bwd_input_bf16_ref(float* dinp, const uint16_t* dout, const int64_t* offs,
                             const uint32_t* wtp, const ConvDims& d, int64_t q0, int64_t q1,
                             int ci0, int ci1) {
  const size_t cin = static_cast<size_t>(d.cin);
  const int cop = (d.cout + 1) / 2;
  for (int64_t q = q0; q < q1; ++q) {
    const uint16_t* g = dout + static_cast<size_t>(q) * 2 * cop;
    for (int ky = 0; ky < d.k; ++ky) {
      for (int kx = 0; kx < d.k; ++kx) {
        float* dst = dinp + offs[q] + (static_cast<size_t>(ky) * d.iwp + kx) * cin;
        const uint32_t* wk = wtp + (static_cast<size_t>(ky) * d.k + kx) * cop * cin;
        for (int ci = ci0; ci < ci1; ++ci) {
          float acc = 0.0f;
          for (int t = 0; t < cop; ++t) acc = dp_pair(acc, pair_at(g + 2 * t), wk[t * cin + ci]);
          dst[ci] += acc;
        }
      }
    }
  }
}

void conv_wgrad_bf16_ref(float* dw, const uint32_t* inp2, const int64_t* offs2,
                         const uint32_t* dout2, const ConvDims& d, int64_t q0, int64_t q1,
                         int co0, int co1) {
  const size_t cout = static_cast<size_t>(d.cout);
  const int run = d.k * d.cin;
  const size_t rs = static_cast<size_t>(d.iwp) * d.cin;
  for (int ky = 0; ky < d.k; ++ky) {
    for (int j = 0; j < run; ++j) {
      for (int co = co0; co < co1; ++co) {
        float& acc = dw[(static_cast<size_t>(ky) * run + j) * cout + co];
        for (int64_t q = q0; q < q1; ++q) {
          acc = dp_pair(acc, inp2[offs2[q] + ky * rs + j], dout2[static_cast<size_t>(q) * cout + co]);
        }
      }
    }
  }
}

}  // namespace
}  // namespace hands::kernels

// The BatchNorm loops are elementwise over channels and identical in every table: the reference
// compiles them without vector flags.
#include "learn/kernels/resnet_impl.hpp"

namespace hands::kernels {

void fill_res_reference(ResTable& t) {
  t.isa = Isa::reference;
  t.conv_fwd = conv_fwd_ref;
  t.conv_bwd_input = conv_bwd_input_ref;
  t.conv_wgrad = conv_wgrad_ref;
  t.bn_sums = res_bn_sums_impl;
  t.bn_apply = res_bn_apply_impl;
  t.bn_bwd_sums = res_bn_bwd_sums_impl;
  t.bn_bwd_apply = res_bn_bwd_apply_impl;
  t.to_bf16 = to_bf16_ref;
  t.pack_pairs = pack_pairs_ref;
  t.conv_fwd_bf16 = conv_fwd_bf16_ref;
  t.conv_bwd_input_bf16 = conv_bwd_input_bf16_ref;
  t.conv_wgrad_bf16 = conv_wgrad_bf16_ref;
}

}  // namespace hands::kernels
