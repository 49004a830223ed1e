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
ArgSpec shift_key() {
  return ArgSpec::string("shift", "",
                         "cube-grasp distribution: a family (height, distractors, textures) or one of "
                         "its distributions (`hands tasks`); empty = the split's");
}
ArgSpec drift_key() {
  return ArgSpec::real("drift", 1.0, 0.0, 4.0,
                       "cube-grasp: scale of the authors' idle end-effector drift (CUBE.md section 1; "
                       "1 = theirs, 0 = an arm that holds still)");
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
  c.shift = args.get_string("shift");
  c.drift = args.get_float("drift");
  return c;
}

void decorate_for(render::AtlasConfig& rc, const envs::Batch& batch) {
  const envs::Task* task = &batch.task();
  const mjModel* m = batch.model();
  rc.decorate = [task, m](const mjData* d, mjvScene* scn) { task->decorate_scene(m, d, scn); };
}

std::vector<envs::Distribution> resolve_distributions(const envs::Task& task, envs::Split split,
                                                      const std::string& shift) {
  const std::vector<std::string> names = task.shifts();
  if (names.empty()) {
    if (!shift.empty()) (void)task.eval_distributions(shift);  // refuses it, naming the key
    return {{envs::to_string(split), split, ""}};
  }
  // A family's name is not the name of any of its distributions.
  auto is_family = [&](const std::string& n) {
    for (const envs::Distribution& d : task.eval_distributions(n)) {
      if (d.name == n) return false;
    }
    return true;
  };
  if (shift == "all") {
    std::vector<envs::Distribution> out;
    for (const std::string& n : names) {
      if (!is_family(n)) continue;
      for (const envs::Distribution& d : task.eval_distributions(n)) {
        bool seen = false;
        for (const envs::Distribution& o : out) seen = seen || o.name == d.name;
        if (!seen) out.push_back(d);
      }
    }
    return out;
  }
  const std::vector<envs::Distribution> family = task.eval_distributions(shift);
  for (const envs::Distribution& d : family) {
    if (d.name == shift) return {d};
  }
  if (split == envs::Split::Train) return {family.front()};
  return {family.begin() + 1, family.end()};
}

Viewed make_viewed(const Args& args) {
  envs::BatchConfig bc = batch_config(args);
  bc.num_envs = static_cast<int>(args.get_int("envs"));
  Viewed v;
  v.batch = std::make_unique<envs::Batch>(bc);
  v.cameras = parse_cameras(v.batch->model(), "cameras", args.get_string("cameras"));
  v.atlas.width = v.atlas.height = static_cast<int>(args.get_int("size"));
  decorate_for(v.atlas, *v.batch);
  return v;
}

}  // namespace hands::tools
