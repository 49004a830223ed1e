// The update as a pipeline (issue 13 item 4): the input gradient with the layer below's ReLU
// backward fused into its tasks (conv3x3_backward_input_relu) against the two separate calls,
// bit for bit, for every algorithm and precision the encoder uses; and the encoder with the
// fused path against the unfused one.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/nn/layers.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::kernels {
namespace {

using test::random_u8;
using test::random_vec;

// A ReLU output: about half exact zeros, the rest positive; also as bf16.
std::vector<float> relu_out(size_t n, uint64_t stream) {
  std::vector<float> y = random_vec(n, stream);
  for (float& v : y) v = v > 0.0f ? v : 0.0f;
  return y;
}

TEST(FusedReluBackward, EqualsInputGradientThenReluBackward) {
  struct Case {
    int ih, iw, cin, cout, stride, batch;
  };
  std::vector<const Table*> tables = {&table_for(Isa::reference)};
  for (Isa isa : test::simd_isas()) tables.push_back(&table_for(isa));
  if (isa_supported(Isa::avx512bf16)) tables.push_back(&table_for(Isa::avx512bf16));
  for (const Table* kp : tables) {
    const Table& k = *kp;
    for (const Case& c : {Case{41, 41, 32, 32, 1, 2}, Case{7, 11, 17, 33, 1, 3},
                          Case{9, 6, 8, 9, 1, 5}, Case{15, 15, 9, 32, 2, 2}}) {
      const Conv3x3Dims d = make_conv3x3_dims(c.ih, c.iw, c.cin, c.cout, c.stride);
      const size_t ni = static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin;
      const size_t no = static_cast<size_t>(c.batch) * d.oh * d.ow * d.cout;
      const auto w = random_vec(static_cast<size_t>(9) * c.cin * c.cout, 51, 0.3f);
      const auto dout = random_vec(no, 52);
      std::vector<float> y = relu_out(ni, 53);
      ConvWorkspace ws(d, c.batch);
      for (Precision p : {Precision::fp32, Precision::bf16}) {
        if (p == Precision::bf16 && !bf16_supported(k)) continue;
        std::vector<uint16_t> y16;
        if (p == Precision::bf16) {
          y16.resize(ni);
          k.to_bf16(y16.data(), y.data(), ni);
        }
        for (ConvAlgo a : {ConvAlgo::direct, ConvAlgo::winograd2, ConvAlgo::winograd4}) {
          SCOPED_TRACE(std::string(k.name) + " " + precision_name(p) + " " + conv_algo_name(a) +
                       " " + std::to_string(c.ih) + "x" + std::to_string(c.iw) + " s" +
                       std::to_string(c.stride));
          std::vector<float> want(ni), got(ni, 9.0f);
          conv3x3_backward_input(want.data(), dout.data(), w.data(), d, c.batch, ws, k, p, a);
          relu_backward(want.data(), want.data(), y.data(), ni);
          conv3x3_backward_input_relu(got.data(), dout.data(), w.data(), y.data(), nullptr, d,
                                      c.batch, ws, k, p, a);
          EXPECT_EQ(got, want) << "fp32 mask";
          if (p == Precision::bf16) {
            std::vector<float> want16(ni), got16(ni, 9.0f);
            conv3x3_backward_input(want16.data(), dout.data(), w.data(), d, c.batch, ws, k, p, a);
            relu_backward_bf16(want16.data(), want16.data(), y16.data(), ni);
            conv3x3_backward_input_relu(got16.data(), dout.data(), w.data(), nullptr, y16.data(),
                                        d, c.batch, ws, k, p, a);
            EXPECT_EQ(got16, want16) << "bf16 mask";
          }
        }
      }
    }
  }
}

TEST(FusedReluBackward, NeedsExactlyOneMask) {
  const Conv3x3Dims d = make_conv3x3_dims(5, 5, 2, 3, 1);
  ConvWorkspace ws(d, 1);
  std::vector<float> din(50), dout(27), w(54), y(50);
  std::vector<uint16_t> y16(50);
  EXPECT_THROW(conv3x3_backward_input_relu(din.data(), dout.data(), w.data(), nullptr, nullptr, d,
                                           1, ws),
               Error);
  EXPECT_THROW(conv3x3_backward_input_relu(din.data(), dout.data(), w.data(), y.data(),
                                           y16.data(), d, 1, ws),
               Error);
}

}  // namespace
}  // namespace hands::kernels

namespace hands::learn {
namespace {

namespace kn = hands::kernels;

// The encoder's gradients with the fused ReLU backward equal the unfused ones bit for bit: fp32
// direct and Winograd F(4x4), bf16 (pipeline on); and 1 vs 2 threads agree with it on.
TEST(FusedReluBackward, EncoderGradientsBitIdenticalToUnfused) {
  const bool fused_before = kn::fused_relu_backward();
  const kn::ConvAlgo algo_before = kn::conv_algo();
  std::vector<std::pair<kn::Precision, kn::ConvAlgo>> runs = {
      {kn::Precision::fp32, kn::ConvAlgo::direct}, {kn::Precision::fp32, kn::ConvAlgo::winograd4}};
  if (kn::bf16_supported(kn::table())) runs.push_back({kn::Precision::bf16, kn::ConvAlgo::direct});
  for (const auto& [prec, algo] : runs) {
    SCOPED_TRACE(std::string(kn::precision_name(prec)) + " " + kn::conv_algo_name(algo));
    ParamStore ps;
    Encoder::Config cfg{44, 44, 9, 32, 4, prec};  // 44 -> 21 -> 19 -> 17 -> 15
    Encoder enc(ps, cfg);
    ps.finalize();
    enc.init(ps, 7, 0);
    const int batch = 5;
    const auto obs = test::random_u8(static_cast<size_t>(batch) * 44 * 44 * 9, 54);
    const auto dh = test::random_vec(static_cast<size_t>(batch) * enc.out_dim(), 55);
    kn::set_conv_algo(algo);
    std::vector<float> grads[3];
    for (int r = 0; r < 3; ++r) {
      test::Threads limit(r == 2 ? 1 : 2);
      kn::set_fused_relu_backward(r != 0);
      Encoder::Acts ea(enc, batch);
      enc.forward(ps, ea, obs.data(), batch);
      ps.zero_grad();
      enc.backward(ps, ea, dh.data());
      grads[r].assign(ps.grads(), ps.grads() + ps.size());
    }
    EXPECT_EQ(grads[1], grads[0]);
    EXPECT_EQ(grads[2], grads[1]);
  }
  kn::set_fused_relu_backward(fused_before);
  kn::set_conv_algo(algo_before);
}

}  // namespace
}  // namespace hands::learn
