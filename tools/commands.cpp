#include "tools/commands.hpp"

namespace hands::tools {

const std::vector<Command>& commands() {
  static const std::vector<Command> kCommands = {command_train(), command_run(), command_render(), command_tasks(),
                                                 command_expert(), command_demos(), command_export(), command_plot(),
                                                 command_report(), command_sweep(), command_sweep_status(),
                                                 command_sweep_task(), command_perf_run(), command_perf_compare()};
  return kCommands;
}

}  // namespace hands::tools
