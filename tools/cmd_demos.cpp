// `hands demos`: records the scripted expert's demonstrations for learner=dac (learn/replay/
// demos.hpp): one episode per layout (env), executed with N(0, noise^2) added to every action
// component while the clean action is stored, every camera rendered at every step (the authors'
// panda_expert_ail.py, CUBE.md sections 6 and 8).
#include <cstdio>
#include <memory>
#include <vector>

#include "core/error.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "learn/replay/demos.hpp"
#include "render/atlas.hpp"
#include "tools/cameras.hpp"
#include "tools/commands.hpp"
#include "tools/common.hpp"

namespace hands::tools {

namespace {

constexpr int kChunk = 32;  // envs stepped and rendered together
constexpr uint64_t kNoiseStream = 0x44454d4f4e000000ull;  // "DEMON": + the env's global index

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= s.size()) {
    const size_t end = s.find(',', at);
    out.push_back(s.substr(at, end == std::string::npos ? std::string::npos : end - at));
    if (end == std::string::npos) break;
    at = end + 1;
  }
  return out;
}

int run(const Args& args) {
  ThreadLimit limit(static_cast<int>(args.get_int("threads")));
  const std::string out = args.get_string("out");
  if (out.empty()) throw ArgError("out", "give the demonstrations file to write (out=FILE)");
  envs::BatchConfig c = batch_config(args);
  const int episodes = static_cast<int>(args.get_int("episodes"));
  const int size = static_cast<int>(args.get_int("size"));
  const double noise = args.get_float("noise");
  c.action_repeat = static_cast<int>(args.get_int("action_repeat"));
  // The time limit is in env steps: the task's episode at repeat 2 (the trainer's default).
  c.episode_steps = envs::make_task(c.task)->info().episode_steps * 2 / c.action_repeat;
  {
    const std::unique_ptr<envs::Task> task = envs::make_task(c.task);
    const std::vector<envs::Distribution> dists = resolve_distributions(*task, c.split, c.shift);
    if (dists.size() != 1) {
      throw ArgError("shift", "'" + c.shift + "' names " + std::to_string(dists.size()) +
                                  " distributions; demonstrations are recorded on one (name it)");
    }
    c.split = dists.front().split;
    c.shift = dists.front().shift;
  }
  learn::Demos d;
  d.task = c.task;
  d.shift = c.shift.empty() ? envs::to_string(c.split) : c.shift;
  d.cameras = split_commas(args.get_string("cameras"));
  d.height = d.width = size;
  d.frame_stack = static_cast<int>(args.get_int("frame_stack"));
  d.action_repeat = c.action_repeat;
  d.noise = noise;
  d.seed = c.seed;
  int64_t wins = 0;
  for (int first = 0; first < episodes; first += kChunk) {
    c.first_env = first;
    c.num_envs = std::min(kChunk, episodes - first);
    envs::Batch batch(c);
    d.action_dim = batch.action_dim();
    const std::vector<int> cams = parse_cameras(batch.model(), "cameras", args.get_string("cameras"));
    render::AtlasConfig rc;
    rc.width = rc.height = size;
    decorate_for(rc, batch);
    render::Atlas atlas(batch.model(), batch.size(), cams, rc);
    const int n = batch.size(), A = batch.action_dim(), C = static_cast<int>(cams.size());
    const size_t obs_env = static_cast<size_t>(C) * d.frame_bytes();
    std::vector<Rng> rngs;
    for (int i = 0; i < n; ++i) rngs.emplace_back(c.seed, kNoiseStream + uint64_t(first + i));
    std::vector<std::vector<uint8_t>> obs(n);
    std::vector<std::vector<float>> acts(n);
    std::vector<uint8_t> over(n, 0), terminal(n, 0), won(n, 0);
    atlas.draw(batch.data());
    for (int i = 0; i < n; ++i) obs[i].assign(atlas.obs() + i * obs_env, atlas.obs() + (i + 1) * obs_env);
    std::vector<float> clean(static_cast<size_t>(n) * A), noisy(clean.size());
    for (int t = 1; t <= batch.config().episode_steps; ++t) {
      batch.expert_actions(clean.data());
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < A; ++j) {
          const size_t k = static_cast<size_t>(i) * A + j;
          noisy[k] = clean[k] + static_cast<float>(noise) * rngs[i].normal();
        }
      }
      batch.step(noisy.data());
      atlas.draw(batch.data());
      for (int i = 0; i < n; ++i) {
        if (over[i]) continue;
        acts[i].insert(acts[i].end(), clean.begin() + i * A, clean.begin() + (i + 1) * A);
        obs[i].insert(obs[i].end(), atlas.obs() + i * obs_env, atlas.obs() + (i + 1) * obs_env);
        won[i] = batch.episode_success()[i];
        terminal[i] = batch.terminal()[i];
        over[i] = batch.done()[i];
      }
    }
    for (int i = 0; i < n; ++i) {
      const int steps = static_cast<int>(acts[i].size()) / A;
      d.add_episode(obs[i].data(), acts[i].data(), steps, terminal[i], won[i]);
      wins += won[i];
    }
  }
  learn::save_demos(out, d);
  std::printf("%s: %d %s demonstrations on %s (seed %llu, noise %.3g, action repeat %d), %lld transitions, "
              "%lld/%d succeeded, %lld ended by success, cameras %s, %dx%d\n",
              out.c_str(), episodes, d.task.c_str(), d.shift.c_str(), static_cast<unsigned long long>(d.seed),
              noise, d.action_repeat, static_cast<long long>(d.transitions()), static_cast<long long>(wins),
              episodes, static_cast<long long>(d.terminal_episodes()), args.get_string("cameras").c_str(),
              size, size);
  return 0;
}

}  // namespace

Command command_demos() {
  return {"demos", "record the scripted expert's demonstrations for learner=dac",
          [] {
            return Args("demos",
                        "Records one episode of the scripted expert per layout, executed with Gaussian\n"
                        "action noise, storing the clean actions and every camera's frames, into a\n"
                        "demonstrations file for `hands train learner=dac demos=FILE`.",
                        {task_key(), split_key(), shift_key(), drift_key(),
                         ArgSpec::integer("episodes", 25, 1, 100000, "episodes (one per layout)"),
                         ArgSpec::string("out", "", "the demonstrations file to write"),
                         ArgSpec::string("cameras", "h,3", "comma-separated cameras to record"),
                         ArgSpec::integer("size", 84, 24, 256, "image height and width"),
                         ArgSpec::integer("frame_stack", 3, 1, 16, "frames per observation the trainer stacks"),
                         ArgSpec::real("noise", 0.1, 0, 10,
                                       "std of the Gaussian noise added to the executed action (stored clean)"),
                         ArgSpec::integer("action_repeat", 1, 1, 8,
                                          "env steps per action (learner=dac's: 1, the paper's Table 6)"),
                         ArgSpec::integer("seed", 0, 0, INT64_MAX, "layout and noise seed"), threads_key()});
          },
          run};
}

}  // namespace hands::tools
