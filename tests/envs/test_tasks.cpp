#include <gtest/gtest.h>

#include <vector>

#include "core/error.hpp"
#include "envs/batch.hpp"

namespace hands::envs {

namespace {

struct ExpertResult {
  int successes = 0, episodes = 0;
  float min_reward = 1e9f, max_reward = -1e9f;
};

// Runs the expert for one full episode in every env.
ExpertResult run_expert(const std::string& task, Split split, int n, uint64_t seed) {
  BatchConfig c;
  c.task = task;
  c.num_envs = n;
  c.seed = seed;
  c.split = split;
  Batch batch(c);
  std::vector<float> a(static_cast<size_t>(n) * batch.action_dim());
  ExpertResult r;
  for (int t = 0; t < batch.config().episode_steps; ++t) {
    batch.expert_actions(a.data());
    batch.step(a.data());
    for (int i = 0; i < n; ++i) {
      r.min_reward = std::min(r.min_reward, batch.reward()[i]);
      r.max_reward = std::max(r.max_reward, batch.reward()[i]);
    }
  }
  for (int i = 0; i < n; ++i) r.successes += batch.episode_success()[i];
  r.episodes = n;
  return r;
}

}  // namespace

class TaskTest : public ::testing::TestWithParam<std::string> {};

TEST_P(TaskTest, LayoutsRespectTheirSplit) {
  auto task = make_task(GetParam());
  Rng rng(3, 4);
  for (int i = 0; i < 500; ++i) {
    EXPECT_TRUE(task->in_narrow(task->sample_layout(rng, Split::Train)));
    const Layout test = task->sample_layout(rng, Split::Test);
    for (size_t o = 0; o < task->info().objects.size(); ++o) {
      const ObjectBoxes& box = task->info().objects[o];
      EXPECT_FALSE(box.narrow.contains_xy(test.pos[o])) << box.name;
      for (int k = 0; k < 3; ++k) {
        EXPECT_GE(test.pos[o][k], box.wide.lo[k]);
        EXPECT_LE(test.pos[o][k], box.wide.hi[k]);
      }
    }
  }
}

TEST_P(TaskTest, FixedTestLayoutsAreFixed) {
  auto task = make_task(GetParam());
  const auto a = fixed_layouts(*task, Split::Test), b = fixed_layouts(*task, Split::Test);
  ASSERT_EQ(a.size(), 20u);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].pos, b[i].pos);
  EXPECT_NE(a[0].pos, a[1].pos);
}

TEST_P(TaskTest, ExpertSucceedsAndRewardIsBounded) {
  const int64_t warnings_before = mujoco_warning_count();
  for (Split split : {Split::Train, Split::Test}) {
    const ExpertResult r = run_expert(GetParam(), split, 20, 11);
    // reach-hard's far-left test goals (x <~ -0.36, ~12 % of test layouts) are out of the arm's
    // reach, as in the authors' setup: its test split asks for the reachable share only (its own
    // test, ReachHard.ExpertReachesEveryReachableTestGoalAndNoFarLeftOne, checks which ones).
    const int need = split == Split::Train ? 19 : (GetParam() == "reach-hard" ? 15 : 18);
    EXPECT_GE(r.successes, need) << to_string(split);
    // Agent-step rewards are sums of two env-step rewards in [0, 10].
    EXPECT_GE(r.min_reward, 0.f);
    EXPECT_LE(r.max_reward, 20.f);
    EXPECT_GT(r.max_reward, 10.f) << "the expert reaches the reward's top band";
  }
  EXPECT_EQ(mujoco_warning_count(), warnings_before);
}

TEST_P(TaskTest, RandomPolicyRewardInRangeAndTopBandMeansSuccess) {
  BatchConfig c;
  c.task = GetParam();
  c.num_envs = 8;
  c.action_repeat = 1;  // per env step, so rewards are the task's own [0, 10]
  Batch batch(c);
  Rng rng(9, 9);
  std::vector<float> a(static_cast<size_t>(8) * batch.action_dim());
  for (int t = 0; t < 300; ++t) {
    for (float& v : a) v = 2.f * rng.uniform() - 1.f;
    batch.step(a.data());
    for (int i = 0; i < 8; ++i) {
      EXPECT_GE(batch.reward()[i], 0.f);
      EXPECT_LE(batch.reward()[i], 10.f);
      if (batch.reward()[i] >= 9.9f) {
        EXPECT_TRUE(batch.success()[i]);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllTasks, TaskTest, ::testing::ValuesIn(meta_world_task_names()),
                         [](const auto& param_info) {
                           std::string s = param_info.param;
                           for (char& ch : s) ch = ch == '-' ? '_' : ch;
                           return s;
                         });

TEST(Tasks, UnknownTaskIsAnArgError) {
  try {
    make_task("pick-place");
    FAIL();
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "task");
  }
}

}  // namespace hands::envs
