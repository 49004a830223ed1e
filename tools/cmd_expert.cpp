// `hands expert`: the scripted expert's success rate on train or test layouts (for the cube
// suite: on each distribution `split` and `shift` name, one line each).
#include <cstdio>
#include <vector>

#include "core/rng.hpp"
#include "core/threads.hpp"
#include "tools/commands.hpp"
#include "tools/common.hpp"

namespace hands::tools {

namespace {

constexpr uint64_t kPolicyStream = 0x52414e44ull << 32;  // "RAND": + the env's index

int run(const Args& args) {
  ThreadLimit limit(static_cast<int>(args.get_int("threads")));
  envs::BatchConfig c = batch_config(args);
  const int64_t episodes = args.get_int("episodes");
  c.num_envs = static_cast<int>(episodes);
  c.action_repeat = static_cast<int>(args.get_int("action_repeat"));
  if (c.action_repeat != 2) {
    // The time limit is in env steps: the task's episode at repeat 2, as many env steps here.
    c.episode_steps = envs::make_task(c.task)->info().episode_steps * 2 / c.action_repeat;
  }
  const std::string policy = args.get_string("policy");
  const std::unique_ptr<envs::Task> task = envs::make_task(c.task);
  const std::vector<envs::Distribution> dists = resolve_distributions(*task, c.split, c.shift);
  for (const envs::Distribution& dist : dists) {
    c.split = dist.split;
    c.shift = dist.shift;
    envs::Batch batch(c);
    std::vector<float> actions(static_cast<size_t>(batch.size()) * batch.action_dim());
    // One episode per env: an env whose episode ended (the cube suite ends at success) is not
    // followed into the next one.
    std::vector<int> first_success(batch.size(), -1);
    std::vector<uint8_t> over(batch.size(), 0);
    const int a_dim = batch.action_dim();
    std::vector<Rng> rngs;  // per env (seed, index): the same actions whatever the thread count
    for (int i = 0; i < batch.size(); ++i) rngs.emplace_back(c.seed, kPolicyStream + uint64_t(i));
    for (int t = 1; t <= batch.config().episode_steps; ++t) {
      if (policy == "expert") {
        batch.expert_actions(actions.data());
      } else {
        for (int i = 0; i < batch.size(); ++i) {
          for (int k = 0; k < a_dim; ++k) {
            actions[size_t(i) * a_dim + k] = policy == "random" ? 2.f * rngs[i].uniform() - 1.f : 0.f;
          }
        }
      }
      batch.step(actions.data());
      for (int i = 0; i < batch.size(); ++i) {
        if (over[i]) continue;
        if (first_success[i] < 0 && batch.success()[i]) first_success[i] = t;
        over[i] = batch.done()[i];
      }
    }
    int64_t wins = 0, first_success_sum = 0;
    for (int i = 0; i < batch.size(); ++i) {
      if (first_success[i] >= 0) {
        ++wins;
        first_success_sum += first_success[i];
      }
    }
    std::printf("%s %s, %s layouts, seed %lld: %lld/%lld episodes succeeded (%.1f%%), first"
                " success at agent step %.1f on average\n",
                c.task.c_str(), policy.c_str(), dist.name.c_str(), static_cast<long long>(c.seed),
                static_cast<long long>(wins), static_cast<long long>(episodes),
                100.0 * static_cast<double>(wins) / static_cast<double>(episodes),
                wins ? static_cast<double>(first_success_sum) / static_cast<double>(wins) : 0.0);
  }
  return 0;
}

}  // namespace

Command command_expert() {
  return {"expert", "measure the scripted expert's success rate",
          [] {
            return Args("expert",
                        "Runs the task's scripted expert (or policy=random: uniform actions in [-1, 1], "
                        "policy=zero: a = 0) for one episode per layout.",
                        {task_key(), split_key(), shift_key(), drift_key(),
                         ArgSpec::integer("episodes", 100, 1, 100000, "episodes (one per env)"),
                         ArgSpec::integer("action_repeat", 1, 1, 8,
                                          "env steps per action (1: as the authors' expert acts, for "
                                          "DAgger labels and DAC demos; DrQ's agents act at 2)"),
                         ArgSpec::integer("seed", 0, 0, INT64_MAX, "layout seed"),
                         ArgSpec::choice("policy", "expert", {"expert", "random", "zero"},
                                         "who acts: the scripted expert, uniform random actions, or a = 0"),
                         threads_key()});
          },
          run};
}

}  // namespace hands::tools
