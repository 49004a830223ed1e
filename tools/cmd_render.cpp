// `hands render`: a PNG grid of every camera of every env, so a person can check what the agent
// sees (rows = envs, columns = cameras).
#include <cstdio>
#include <string>
#include <vector>

#include "core/threads.hpp"
#include "tools/cameras.hpp"
#include "tools/commands.hpp"
#include "tools/common.hpp"

namespace hands::tools {

namespace {

// The cube suite's 25 table textures (row-major: the 5 train ones, then the 20 held-out ones) as
// one 5 x 5 grid, from the pixels the task wrote into the model.
int write_textures(const Args& args) {
  envs::BatchConfig bc = batch_config(args);
  bc.num_envs = 1;
  envs::Batch batch(bc);
  const mjModel* m = batch.model();
  const int k0 = mj_name2id(m, mjOBJ_TEXTURE, "table_tex1");
  if (k0 < 0) throw ArgError("textures", bc.task + " has no table textures");
  const int w = m->tex_width[k0], h = m->tex_height[k0];
  std::vector<uint8_t> chw(static_cast<size_t>(25) * 3 * h * w);
  for (int k = 0; k < 25; ++k) {
    const int id = mj_name2id(m, mjOBJ_TEXTURE, ("table_tex" + std::to_string(k + 1)).c_str());
    const uint8_t* rgb = m->tex_rgb + m->tex_adr[id];
    for (int p = 0; p < h * w; ++p) {
      for (int c = 0; c < 3; ++c) chw[(static_cast<size_t>(k) * 3 + c) * h * w + p] = rgb[3 * p + c];
    }
  }
  const std::string out = args.get_string("out");
  render::write_grid_png(out, chw.data(), 5, 5, h, w);
  std::printf("wrote %s: the 25 table textures (first row: train; the rest: held-out), %dx%d each\n",
              out.c_str(), w, h);
  return 0;
}

int run(const Args& args) {
  ThreadLimit limit(static_cast<int>(args.get_int("threads")));
  if (args.get_bool("textures")) return write_textures(args);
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
              rc.width, rc.height,
              (args.get_string("shift").empty() ? args.get_string("split") : args.get_string("shift")).c_str(),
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
                         split_key(), shift_key(), drift_key(), ArgSpec::integer("seed", 0, 0, INT64_MAX, "layout seed"),
                         cameras_key("h,3"),
                         ArgSpec::integer("size", 84, 16, 1024, "image height and width"),
                         ArgSpec::integer("steps", 0, 0, 100000, "expert steps before drawing"),
                         ArgSpec::string("out", "grid.png", "output PNG"),
                         ArgSpec::boolean("textures", false,
                                          "cube-grasp: write its 25 table textures as a 5 x 5 grid instead"),
                         threads_key()});
          },
          run};
}

}  // namespace hands::tools
