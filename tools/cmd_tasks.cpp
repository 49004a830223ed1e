// `hands tasks`: every task with its observability, objects and train/test boxes.
#include <cstdio>
#include <string>
#include <vector>

#include "envs/task.hpp"
#include "tools/commands.hpp"

namespace hands::tools {

namespace {

std::string vec(const envs::Vec3& v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "(%.3g, %.3g, %.3g)", v[0], v[1], v[2]);
  return buf;
}

int run(const Args&) {
  for (const auto& name : envs::task_names()) {
    const auto task = envs::make_task(name);
    const envs::TaskInfo& t = task->info();
    std::printf("%s\n  observability %s, action %d-D, proprio %d-D, %d agent steps per episode\n",
                t.name.c_str(), envs::to_string(t.observability), t.action_dim, t.proprio_dim,
                t.episode_steps);
    std::printf("  hand init %s, hand box %s - %s\n", vec(t.hand_init).c_str(),
                vec(t.hand_low).c_str(), vec(t.hand_high).c_str());
    const std::vector<std::string> shifts = task->shifts();
    if (shifts.empty()) {
      for (const auto& o : t.objects) {
        std::printf("  %-8s train %s - %s\n  %-8s test  %s - %s minus train\n", o.name.c_str(),
                    vec(o.narrow.lo).c_str(), vec(o.narrow.hi).c_str(), "", vec(o.wide.lo).c_str(),
                    vec(o.wide.hi).c_str());
      }
      if (!t.notes.empty()) std::printf("  note: %s\n", t.notes.c_str());
      continue;
    }
    // The cube suite: the same boxes for every distribution; the shifts change the table, the
    // distractors and the textures. One line per family: its train and test distributions.
    for (const auto& o : t.objects) {
      std::printf("  %-11s %s - %s\n", o.name.c_str(), vec(o.narrow.lo).c_str(), vec(o.narrow.hi).c_str());
    }
    for (const char* family : {"height", "distractors", "textures"}) {
      const std::vector<envs::Distribution> d = task->eval_distributions(family);
      std::string tests;
      for (size_t i = 1; i < d.size(); ++i) tests += (i > 1 ? ", " : "") + d[i].name;
      std::printf("  shift=%-11s train %s; test %s\n", family, d.front().name.c_str(), tests.c_str());
    }
  }
  return 0;
}

}  // namespace

Command command_tasks() {
  return {"tasks", "list the tasks, their observability, objects and train/test layout boxes",
          [] { return Args("tasks", "Lists every task with its layout boxes.", {}); }, run};
}

}  // namespace hands::tools
