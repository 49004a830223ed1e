// Keys several commands share, and turning them into configs.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "core/args.hpp"
#include "envs/batch.hpp"
#include "render/atlas.hpp"

namespace hands::tools {

ArgSpec task_key();
ArgSpec split_key();
// The task's named distribution (the cube suite's shifts: `hands tasks` lists them).
ArgSpec shift_key();
ArgSpec drift_key();
ArgSpec threads_key();
ArgSpec cameras_key(const std::string& def);

envs::Split parse_split(const Args& args);
// A batch config from the task, seed and split keys (the caller sets num_envs).
envs::BatchConfig batch_config(const Args& args);

// What `hands run` and `hands render` build from the task/envs/seed/split/cameras/size keys: the
// batch, the camera ids and the atlas settings.
struct Viewed {
  std::unique_ptr<envs::Batch> batch;
  std::vector<int> cameras;
  render::AtlasConfig atlas;
};
Viewed make_viewed(const Args& args);

// Atlas settings that draw the batch's per-env looks (Task::decorate_scene). The batch (its task
// and model) must outlive the atlas.
void decorate_for(render::AtlasConfig& rc, const envs::Batch& batch);

// The distributions a (split, shift) pair on the command line names: Meta-World's split; for the
// cube suite a named distribution, a family's train (split=train) or all of its test
// distributions (split=test), or every distribution (shift=all).
std::vector<envs::Distribution> resolve_distributions(const envs::Task& task, envs::Split split,
                                                      const std::string& shift);

}  // namespace hands::tools
