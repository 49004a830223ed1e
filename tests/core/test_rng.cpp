#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "core/rng.hpp"

namespace hands {

// Known-answer test from the Philox4x32-10 paper's reference vectors (Random123 kat_vectors).
TEST(Philox, KnownAnswer) {
  auto zero = philox4x32({0, 0, 0, 0}, {0, 0});
  EXPECT_EQ(zero[0], 0x6627e8d5u);
  EXPECT_EQ(zero[1], 0xe169c58du);
  EXPECT_EQ(zero[2], 0xbc57ac4cu);
  EXPECT_EQ(zero[3], 0x9b00dbd8u);
  auto ones = philox4x32({0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu},
                         {0xffffffffu, 0xffffffffu});
  EXPECT_EQ(ones[0], 0x408f276du);
  EXPECT_EQ(ones[1], 0x41c83b0eu);
  EXPECT_EQ(ones[2], 0xa20bc7c6u);
  EXPECT_EQ(ones[3], 0x6d5451fdu);
}

TEST(Rng, StreamsDifferAndRepeat) {
  Rng a(7, 0), b(7, 1), c(7, 0);
  std::set<uint32_t> seen;
  for (int i = 0; i < 100; ++i) {
    const uint32_t x = a.next_u32();
    EXPECT_EQ(x, c.next_u32());
    EXPECT_NE(x, b.next_u32());
  }
}

TEST(Rng, StateRoundTrip) {
  Rng a(3, 9);
  for (int i = 0; i < 7; ++i) a.next_u32();
  Rng b;
  b.set_state(a.state());
  for (int i = 0; i < 20; ++i) EXPECT_EQ(a.next_u32(), b.next_u32());
}

TEST(Rng, NormalMoments) {
  Rng r(1, 2);
  double s = 0, s2 = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = r.normal();
    s += x;
    s2 += x * x;
  }
  EXPECT_NEAR(s / n, 0.0, 0.01);
  EXPECT_NEAR(s2 / n, 1.0, 0.02);
}

TEST(Rng, UniformRange) {
  Rng r(5, 5);
  for (int i = 0; i < 10000; ++i) {
    const double u = r.uniform(-2.0, 3.0);
    EXPECT_GE(u, -2.0);
    EXPECT_LT(u, 3.0);
    EXPECT_LT(r.below(7), 7u);
  }
}

}  // namespace hands
