// Layers at the real DrQ-v2 shapes (small batch), SIMD against the reference; thread-count
// determinism of a whole encoder + trunk backward; the flat parameter layout.
#include <gtest/gtest.h>

#include <tbb/parallel_for.h>

#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "core/error.hpp"
#include "core/threads.hpp"
#include "learn/kernels/profile.hpp"
#include "learn/nn/layers.hpp"
#include "tests/learn/test_util.hpp"

namespace hands::learn {
namespace {

namespace kn = hands::kernels;
using test::max_err;
using test::random_u8;
using test::random_vec;

struct Net {
  ParamStore ps;
  Encoder enc;
  Trunk trunk;
  Net(const Encoder::Config& cfg, int width)
      : enc(ps, cfg), trunk(ps, enc.out_dim(), width) {
    ps.finalize();
    enc.init(ps, 42, 0);
    trunk.init(ps, 42, 100);
  }
};

// Forward + backward of encoder + trunk; returns (z, grads).
std::pair<std::vector<float>, std::vector<float>> run(Net& net, const std::vector<uint8_t>& obs,
                                                      int batch, const kn::Table& k) {
  Encoder::Acts ea(net.enc, batch);
  Trunk::Acts ta(net.trunk, batch);
  const float* h = net.enc.forward(net.ps, ea, obs.data(), batch, k);
  const float* z = net.trunk.forward(net.ps, ta, h, batch, k);
  std::vector<float> zc(z, z + static_cast<size_t>(batch) * net.trunk.width());
  const auto dz = random_vec(zc.size(), 3);
  std::vector<float> dh(static_cast<size_t>(batch) * net.enc.out_dim());
  net.ps.zero_grad();
  net.trunk.backward(net.ps, ta, dz.data(), dh.data(), k);
  net.enc.backward(net.ps, ea, dh.data(), k);
  return {zc, std::vector<float>(net.ps.grads(), net.ps.grads() + net.ps.size())};
}

TEST(Encoder, DrQv2ShapesSimdMatchesReference) {
  Net net({84, 84, 9, 32, 4}, 50);
  EXPECT_EQ(net.enc.out_dim(), 39200);
  const int dims[] = {41, 39, 37, 35};
  for (int i = 0; i < 4; ++i) EXPECT_EQ(net.enc.convs()[i].dims.oh, dims[i]);
  const int batch = 2;
  const auto obs = random_u8(static_cast<size_t>(batch) * 84 * 84 * 9, 1);
  const auto ref = run(net, obs, batch, kn::table_for(kn::Isa::reference));
  for (kn::Isa isa : test::simd_isas()) {
    SCOPED_TRACE(kn::isa_name(isa));
    const auto got = run(net, obs, batch, kn::table_for(isa));
    EXPECT_LE(max_err(got.first, ref.first, 1e-4, 1e-3), 1.0);
    // Gradients sum ~2 x 35 x 35 products per weight, through three input-gradient layers.
    double gmax = 0.0;
    for (float g : ref.second) gmax = std::max(gmax, static_cast<double>(std::fabs(g)));
    EXPECT_LE(max_err(got.second, ref.second, 1e-4 * gmax, 1e-3), 1.0);
  }
}

// The breakdown bench_update reports: with profiling on, every layer's forward / gradients land
// in their own section (names as bench_update prints them) with one call each; off, nothing.
TEST(Encoder, ProfileSectionsPerLayer) {
  namespace prof = hands::kernels::profile;
  Net net({32, 32, 9, 32, 4}, 50);
  const int batch = 3;
  const auto obs = random_u8(static_cast<size_t>(batch) * 32 * 32 * 9, 7);
  prof::reset();
  run(net, obs, batch, kn::table());
  EXPECT_TRUE(prof::snapshot().empty());
  prof::set_enabled(true);
  run(net, obs, batch, kn::table());
  prof::set_enabled(false);
  std::set<std::string> names;
  for (const prof::Entry& e : prof::snapshot()) {
    names.insert(e.name);
    EXPECT_FALSE(e.cpu) << e.name;  // fp32: no conversion sections
    EXPECT_GT(e.seconds, 0.0) << e.name;
    if (e.name.rfind("conv", 0) == 0) {
      EXPECT_EQ(e.calls, 1) << e.name;
    }
  }
  for (const char* want : {"conv1 fwd", "conv2 fwd", "conv3 fwd", "conv4 fwd", "conv1 wgrad",
                           "conv2 wgrad", "conv4 wgrad", "relu bwd", "trunk linear fwd",
                           "trunk linear bwd", "trunk ln+tanh"}) {
    EXPECT_EQ(names.count(want), 1u) << want;
  }
  // The input gradients (with the layer below's ReLU backward fused in when switched on).
  const std::string dgrad = kn::fused_relu_backward() ? " dgrad+relu" : " dgrad";
  for (int l = 2; l <= 4; ++l) EXPECT_EQ(names.count("conv" + std::to_string(l) + dgrad), 1u) << l;
  EXPECT_EQ(names.count("conv1" + dgrad), 0u);  // the first layer needs no input gradient
  prof::reset();
  EXPECT_TRUE(prof::snapshot().empty());
}

TEST(Encoder, BitIdenticalFor1And2Threads) {
  Net net({32, 32, 9, 32, 4}, 50);  // 32 -> 15 -> 13 -> 11 -> 9
  const int batch = 9;              // three weight-gradient chunks, one ragged
  const auto obs = random_u8(static_cast<size_t>(batch) * 32 * 32 * 9, 2);
  std::pair<std::vector<float>, std::vector<float>> one, two;
  {
    test::Threads limit(1);
    one = run(net, obs, batch, kn::table());
  }
  {
    test::Threads limit(2);
    two = run(net, obs, batch, kn::table());
  }
  EXPECT_EQ(one.first, two.first);
  EXPECT_EQ(one.second, two.second);
}

// The 1-thread runs above must really use one thread: count the threads a parallel loop touches.
TEST(Threads, LimitTakesEffect) {
  for (int n : {1, 2}) {
    test::Threads limit(n);
    std::mutex mu;
    std::set<std::thread::id> ids;
    tbb::parallel_for(0, 256, [&](int) {
      volatile double x = 0.0;
      for (int i = 0; i < 20000; ++i) x = x + i;
      const std::lock_guard<std::mutex> lock(mu);
      ids.insert(std::this_thread::get_id());
    });
    EXPECT_LE(static_cast<int>(ids.size()), n);
  }
}

TEST(ParamStore, OneFlatLayoutAndAdam) {
  ParamStore ps;
  const Mlp mlp(ps, 5, 8, 2);
  ps.finalize();
  mlp.init(ps, 1, 2);
  EXPECT_GE(ps.size(), static_cast<size_t>(5 * 8 + 8 + 8 * 8 + 8 + 8 * 2 + 2));
  EXPECT_EQ(mlp.layer(0).w % 16, 0u);
  // One Adam step moves every parameter with a gradient by about lr.
  std::vector<float> before(ps.params(), ps.params() + ps.size());
  for (size_t i = 0; i < ps.size(); ++i) ps.grads()[i] = (i % 2) ? 1.0f : -1.0f;
  ps.adam_step({});
  EXPECT_EQ(ps.step(), 1);
  for (size_t i = 0; i < ps.size(); ++i) EXPECT_NEAR(ps.params()[i] - before[i], (i % 2) ? -1e-4f : 1e-4f, 1e-7f);
  ParamStore target;
  const Mlp mlp2(target, 5, 8, 2);
  target.finalize();
  target.copy_params_from(ps);
  EXPECT_EQ(std::vector<float>(target.params(), target.params() + target.size()),
            std::vector<float>(ps.params(), ps.params() + ps.size()));
  for (size_t i = 0; i < ps.size(); ++i) ps.params()[i] += 1.0f;
  target.soft_update_from(ps, 0.01f);
  for (size_t i = 0; i < ps.size(); ++i) EXPECT_NEAR(target.params()[i], ps.params()[i] - 0.99f, 1e-6f);
}

TEST(Layers, TrunkWidthIsAParameterAndBatchIsChecked) {
  Net net({48, 48, 9, 32, 4}, 100);  // 48 -> 23 -> 21 -> 19 -> 17
  EXPECT_EQ(net.enc.out_dim(), 17 * 17 * 32);
  EXPECT_EQ(net.trunk.width(), 100);
  Encoder::Acts ea(net.enc, 2, false);  // forward only
  const auto obs = random_u8(static_cast<size_t>(3) * 48 * 48 * 9, 3);
  EXPECT_THROW(net.enc.forward(net.ps, ea, obs.data(), 3), Error);
  Trunk::Acts ta(net.trunk, 2);
  const float* h = net.enc.forward(net.ps, ea, obs.data(), 2);
  const float* z = net.trunk.forward(net.ps, ta, h, 2);
  for (int i = 0; i < 200; ++i) {
    ASSERT_LT(std::fabs(z[i]), 1.0f);
  }
  std::vector<float> d(static_cast<size_t>(2) * net.enc.out_dim());
  EXPECT_THROW(net.enc.backward(net.ps, ea, d.data()), Error);
}

}  // namespace
}  // namespace hands::learn
