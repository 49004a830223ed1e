#include <functional>
#include <utility>

#include "core/error.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {
using Maker = std::unique_ptr<Task> (*)();
const std::vector<std::pair<std::string, Maker>>& registry() {
  static const std::vector<std::pair<std::string, Maker>> kTasks = {
      {"button-press", make_button_press},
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

std::vector<std::string> task_names() {
  std::vector<std::string> out;
  for (const auto& [n, make] : registry()) out.push_back(n);
  return out;
}

}  // namespace hands::envs
