// The subcommands of `hands`. Each takes validated key=value arguments. A name may be two words
// ("perf run"): `hands perf run key=value ...`.
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "core/args.hpp"

namespace hands::tools {

struct Command {
  std::string name;
  std::string summary;
  std::function<Args()> make_args;
  std::function<int(const Args&)> run;
};

const std::vector<Command>& commands();

Command command_train();
Command command_run();
Command command_render();
Command command_tasks();
Command command_expert();
Command command_demos();
Command command_export();
Command command_plot();
Command command_report();
Command command_sweep();
Command command_sweep_status();
Command command_sweep_task();
Command command_perf_run();
Command command_perf_compare();

}  // namespace hands::tools
