#include <gtest/gtest.h>

#include "core/args.hpp"
#include "core/error.hpp"

namespace hands {

namespace {
Args make() {
  return Args("demo", "a demo", {ArgSpec::integer("envs", 8, 1, 1024, "number of envs"),
                                 ArgSpec::real("lr", 1e-4, 0, 1, "learning rate"),
                                 ArgSpec::choice("task", "button-press", {"button-press", "soccer"},
                                                 "task"),
                                 ArgSpec::boolean("test", false, "test layouts")});
}

std::string error_key(const std::vector<std::string>& words) {
  Args a = make();
  try {
    a.parse(words);
  } catch (const ArgError& e) {
    return e.key();
  }
  return "";
}
}  // namespace

TEST(Args, DefaultsAndOverrides) {
  Args a = make();
  ASSERT_TRUE(a.parse({"envs=32", "task=soccer", "test=true"}));
  EXPECT_EQ(a.get_int("envs"), 32);
  EXPECT_DOUBLE_EQ(a.get_float("lr"), 1e-4);
  EXPECT_EQ(a.get_string("task"), "soccer");
  EXPECT_TRUE(a.get_bool("test"));
  EXPECT_TRUE(a.given("envs"));
  EXPECT_FALSE(a.given("lr"));
}

TEST(Args, SameValueComparesNumbersAsNumbers) {
  Args a = make(), b = make();
  ASSERT_TRUE(a.parse({"lr=1e-4", "envs=08", "test=true"}));
  ASSERT_TRUE(b.parse({"lr=0.0001", "envs=8", "test=true"}));
  EXPECT_TRUE(a.same_value(b, "lr"));
  EXPECT_TRUE(a.same_value(b, "envs"));
  EXPECT_TRUE(a.same_value(b, "test"));
  b.set("lr", "0.0002");
  EXPECT_FALSE(a.same_value(b, "lr"));
  b.set("task", "soccer");
  EXPECT_FALSE(a.same_value(b, "task"));
}

TEST(Args, ErrorsNameTheKey) {
  EXPECT_EQ(error_key({"nope=1"}), "nope");
  EXPECT_EQ(error_key({"envs=0"}), "envs");
  EXPECT_EQ(error_key({"envs=abc"}), "envs");
  EXPECT_EQ(error_key({"envs=3.5"}), "envs");
  EXPECT_EQ(error_key({"lr=nan"}), "lr");
  EXPECT_EQ(error_key({"lr=2"}), "lr");
  EXPECT_EQ(error_key({"task=pick"}), "task");
  EXPECT_EQ(error_key({"test=maybe"}), "test");
  EXPECT_EQ(error_key({"envs=2", "envs=3"}), "envs");
  EXPECT_EQ(error_key({"loose"}), "loose");
}

TEST(Args, HelpListsKeys) {
  Args a = make();
  EXPECT_FALSE(a.parse({"--help"}));
  const std::string h = a.help();
  EXPECT_NE(h.find("envs=8"), std::string::npos);
  EXPECT_NE(h.find("button-press|soccer"), std::string::npos);
}

}  // namespace hands
