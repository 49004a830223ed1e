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

}  // namespace hands::tools
