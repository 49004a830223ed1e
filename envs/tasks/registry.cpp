#include <functional>
#include <utility>

#include "core/error.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {
using Maker = std::unique_ptr<Task> (*)();
const std::vector<std::pair<std::string, Maker>>& registry() {
  static const std::vector<std::pair<std::string, Maker>> kTasks = {
      {"handle-press-side", make_handle_press_side},
      {"button-press", make_button_press},
      {"soccer", make_soccer},
      {"peg-insert-side", make_peg_insert_side},
      {"reach-hard", make_reach_hard},
      {"peg-insert-side-hard", make_peg_insert_side_hard},
      {"peg-insert-side-rot-gripper", make_peg_insert_side_rot_gripper},
      {"peg-insert-side-rot-peg", make_peg_insert_side_rot_peg},
      {"cube-grasp", make_cube_grasp},
  };
  return kTasks;
}
}  // namespace

std::unique_ptr<Task> make_task(const std::string& name) {
  for (const auto& [n, make] : registry()) {
    if (n == name) return make();
  }
  std::string all;
  for (const auto& [n, make] : registry()) all += (all.empty() ? "" : ", ") + n;
  throw ArgError("task", "unknown task '" + name + "' (known: " + all + ")");
}

std::vector<std::string> meta_world_task_names() {
  std::vector<std::string> out;
  for (const auto& [n, make] : registry()) {
    if (make()->info().control == Control::MetaWorld) out.push_back(n);
  }
  return out;
}

std::vector<std::string> task_names() {
  std::vector<std::string> out;
  for (const auto& [n, make] : registry()) out.push_back(n);
  return out;
}

}  // namespace hands::envs
