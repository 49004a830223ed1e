// `hands run`: the batch on its own — uniform random actions, physics + tiled rendering of every
// camera each agent step — printing live throughput and writing a PNG grid of the last frame.
// It measures the simulator side of training (what `hands train` feeds the learner).
#include <cstdio>
#include <filesystem>
#include <vector>

#include "core/files.hpp"
#include "core/npy.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "tools/cameras.hpp"
#include "tools/commands.hpp"
#include "tools/common.hpp"

namespace hands::tools {

namespace {

int run(const Args& args) {
  ThreadLimit limit(static_cast<int>(args.get_int("threads")));
  Viewed v = make_viewed(args);
  envs::Batch& batch = *v.batch;
  const std::vector<int>& cams = v.cameras;
  render::AtlasConfig& rc = v.atlas;
  rc.contexts = static_cast<int>(args.get_int("contexts"));
  const bool draw = args.get_bool("render");
  std::unique_ptr<render::Atlas> atlas;
  if (draw) atlas = std::make_unique<render::Atlas>(batch.model(), batch.size(), cams, rc);

  const int n = batch.size(), a_dim = batch.action_dim();
  const int64_t steps = args.get_int("steps");
  std::vector<float> actions(static_cast<size_t>(n) * a_dim);
  Rng rng(static_cast<uint64_t>(args.get_int("seed")), 0x414354ull);  // "ACT"
  std::printf("hands run: %s, %d envs, %d threads, cameras %s at %dx%d%s, %lld agent steps per env\n",
              batch.task().info().name.c_str(), n, limit.threads(),
              args.get_string("cameras").c_str(), rc.width, rc.height,
              draw ? "" : " (rendering off)", static_cast<long long>(steps));

  // save_npy=DIR: every step's actions, rewards and done flags, and the last step's observations,
  // for checking another driver of the same batch (the Python module's test) bit for bit.
  const std::string npy_dir = args.get_string("save_npy");
  std::vector<float> all_actions, all_rewards;  // (T, N, A), (T, N)
  std::vector<uint8_t> all_done;                 // (T, N)
  if (!npy_dir.empty()) {
    all_actions.reserve(static_cast<size_t>(steps) * actions.size());
    all_rewards.reserve(static_cast<size_t>(steps) * n);
    all_done.reserve(static_cast<size_t>(steps) * n);
  }

  Progress progress;
  int64_t episodes = 0, successes = 0;
  double physics = 0, rendering = 0;
  for (int64_t t = 1; t <= steps; ++t) {
    for (float& a : actions) a = 2.f * rng.uniform() - 1.f;
    Stopwatch w;
    batch.step(actions.data());
    physics += w.seconds();
    if (atlas) {
      w.reset();
      atlas->draw(batch.data());
      rendering += w.seconds();
    }
    if (!npy_dir.empty()) {
      all_actions.insert(all_actions.end(), actions.begin(), actions.end());
      all_rewards.insert(all_rewards.end(), batch.reward(), batch.reward() + n);
      all_done.insert(all_done.end(), batch.done(), batch.done() + n);
    }
    for (int i = 0; i < n; ++i) {
      if (batch.done()[i]) {
        ++episodes;
        successes += batch.episode_success()[i];
      }
    }
    const double secs = progress.elapsed();
    const double agent_steps = static_cast<double>(t) * n;
    const double rate = agent_steps / secs;
    char line[256];
    std::snprintf(line, sizeof(line),
                  "step %lld/%lld | %s agent steps | %s frames | %.0f agent steps/s | %.0f images/s"
                  " | success %lld/%lld | ETA %s",
                  static_cast<long long>(t), static_cast<long long>(steps),
                  format_count(agent_steps).c_str(),
                  format_count(agent_steps * batch.config().action_repeat).c_str(), rate,
                  draw ? rate * static_cast<double>(cams.size()) : 0.0,
                  static_cast<long long>(successes), static_cast<long long>(episodes),
                  format_duration(secs / static_cast<double>(t) * static_cast<double>(steps - t)).c_str());
    progress.update(line, t == steps);
  }
  progress.finish();
  const double total = progress.elapsed(), agent_steps = static_cast<double>(steps) * n;
  std::printf("done: %.0f agent steps/s (%.0f env steps/s), physics %.1f%% render %.1f%% of %.2fs;"
              " %lld MuJoCo instabilities reset\n",
              agent_steps / total, agent_steps * batch.config().action_repeat / total,
              100 * physics / total, 100 * rendering / total, total,
              static_cast<long long>(batch.instabilities()));
  if (atlas) {
    const std::string out = args.get_string("out");
    if (const auto parent = std::filesystem::path(out).parent_path(); !parent.empty()) {
      std::filesystem::create_directories(parent);
    }
    render::write_grid_png(out, atlas->obs(), n, atlas->num_cameras(), rc.height, rc.width);
    std::printf("wrote %s (last frame of every env and camera)\n", out.c_str());
  }
  if (!npy_dir.empty()) {
    namespace fs = std::filesystem;
    fs::create_directories(npy_dir);
    const auto at = [&](const char* name) { return (fs::path(npy_dir) / name).string(); };
    write_npy(at("actions.npy"), all_actions.data(), {steps, n, a_dim});
    write_npy(at("rewards.npy"), all_rewards.data(), {steps, n});
    write_npy(at("done.npy"), all_done.data(), {steps, n});
    write_npy(at("proprio.npy"), batch.proprio(), {n, batch.proprio_dim()});
    if (atlas) {
      write_npy(at("pixels.npy"), atlas->obs(),
                {n, atlas->num_cameras(), 3, rc.height, rc.width});
    }
    std::printf("wrote %s/{actions,rewards,done,proprio%s}.npy\n", npy_dir.c_str(),
                atlas ? ",pixels" : "");
  }
  return 0;
}

}  // namespace

Command command_run() {
  return {"run", "step a batch with random actions and tiled rendering; print throughput",
          [] {
            return Args("run",
                        "Steps a batch of envs with uniform random actions and renders every\n"
                        "camera of every env each agent step; prints live throughput and writes\n"
                        "a PNG grid of the last frame.",
                        {task_key(), ArgSpec::integer("envs", 32, 1, 4096, "number of envs"),
                         ArgSpec::integer("steps", 500, 1, INT64_MAX, "agent steps per env"),
                         split_key(), shift_key(), drift_key(), ArgSpec::integer("seed", 0, 0, INT64_MAX, "seed"),
                         cameras_key("h,3"),
                         ArgSpec::integer("size", 84, 16, 1024, "image height and width"),
                         ArgSpec::boolean("render", true, "render every agent step"),
                         ArgSpec::integer("contexts", 2, 1, 16, "render contexts (threads)"),
                         ArgSpec::string("out", "runs/run-grid.png", "PNG grid of the last frame"),
                         ArgSpec::string("save_npy", "",
                                         "directory for actions.npy (T, N, A), rewards.npy (T, N) and "
                                         "done.npy (T, N) of every step and the last step's pixels.npy "
                                         "(N, C, 3, H, W) and proprio.npy (N, P) (empty: none)"),
                         threads_key()});
          },
          run};
}

}  // namespace hands::tools
