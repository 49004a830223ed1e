// `hands render`: a PNG grid of every camera of every env, so a person can check what the agent
// sees (rows = envs, columns = cameras).
#include <cstdio>
#include <vector>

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
  const render::AtlasConfig& rc = v.atlas;
  render::Atlas atlas(batch.model(), batch.size(), v.cameras, rc);
  // Optionally let the scripted expert act first, to see the task in progress.
  std::vector<float> actions(static_cast<size_t>(batch.size()) * batch.action_dim());
  for (int64_t t = 0; t < args.get_int("steps"); ++t) {
    batch.expert_actions(actions.data());
    batch.step(actions.data());
  }
  atlas.draw(batch.data());
  const std::string out = args.get_string("out");
  render::write_grid_png(out, atlas.obs(), batch.size(), atlas.num_cameras(), rc.height, rc.width);
  std::printf("wrote %s: %d envs x %d cameras (%s) at %dx%d, %s layouts, after %lld expert steps\n",
              out.c_str(), batch.size(), atlas.num_cameras(), args.get_string("cameras").c_str(),
              rc.width, rc.height, args.get_string("split").c_str(),
              static_cast<long long>(args.get_int("steps")));
  return 0;
}

}  // namespace

Command command_render() {
  return {"render", "write a PNG grid of every camera of every env",
          [] {
            return Args("render",
                        "Renders every camera of every env of a batch at reset (or after some\n"
                        "expert steps) and writes one PNG grid: rows = envs, columns = cameras.",
                        {task_key(), ArgSpec::integer("envs", 8, 1, 256, "number of envs"),
                         split_key(), shift_key(), ArgSpec::integer("seed", 0, 0, INT64_MAX, "layout seed"),
                         cameras_key("h,3"),
                         ArgSpec::integer("size", 84, 16, 1024, "image height and width"),
                         ArgSpec::integer("steps", 0, 0, 100000, "expert steps before drawing"),
                         ArgSpec::string("out", "grid.png", "output PNG"), threads_key()});
          },
          run};
}

}  // namespace hands::tools
