#include "tools/common.hpp"

#include "tools/cameras.hpp"

namespace hands::tools {

ArgSpec task_key() {
  return ArgSpec::choice("task", "button-press", envs::task_names(), "task");
}
ArgSpec split_key() {
  return ArgSpec::choice("split", "train", {"train", "test"},
                         "layouts: train (narrow) or test (wide minus narrow)");
}
ArgSpec threads_key() {
  return ArgSpec::integer("threads", 0, 0, 1024, "worker threads (0 = all cores)");
}
ArgSpec cameras_key(const std::string& def) {
  return ArgSpec::string("cameras", def, "comma-separated cameras among h, 3, 3'");
}

envs::Split parse_split(const Args& args) {
  return args.get_string("split") == "test" ? envs::Split::Test : envs::Split::Train;
}

envs::BatchConfig batch_config(const Args& args) {
  envs::BatchConfig c;
  c.task = args.get_string("task");
  c.seed = static_cast<uint64_t>(args.get_int("seed"));
  c.split = parse_split(args);
  return c;
}

Viewed make_viewed(const Args& args) {
  envs::BatchConfig bc = batch_config(args);
  bc.num_envs = static_cast<int>(args.get_int("envs"));
  Viewed v;
  v.batch = std::make_unique<envs::Batch>(bc);
  v.cameras = parse_cameras(v.batch->model(), "cameras", args.get_string("cameras"));
  v.atlas.width = v.atlas.height = static_cast<int>(args.get_int("size"));
  return v;
}

}  // namespace hands::tools
