#include <gtest/gtest.h>

#include <tbb/global_control.h>

#include "core/threads.hpp"

namespace hands {

TEST(Threads, LimitTakesEffectAndEnds) {
  const size_t before = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  {
    ThreadLimit one(1);
    EXPECT_EQ(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism), 1u);
  }
  EXPECT_EQ(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism), before);
}

}  // namespace hands
