// `hands sweep`, `hands sweep status`, `hands sweep-task`: see tools/sweep.hpp.
#include "tools/commands.hpp"
#include "tools/sweep.hpp"

namespace hands::tools {

Command command_sweep() {
  return {"sweep", "run a sweep file's runs locally (jobs=K at once) or as a Slurm job array (backend=slurm)",
          sweep_args, sweep};
}

Command command_sweep_status() {
  return {"sweep status", "the state of a sweep's runs (from their directories, and squeue if reachable)",
          sweep_status_args, sweep_status};
}

Command command_sweep_task() {
  return {"sweep-task", "one run of a sweep directory, by index (what sbatch.sh execs)", sweep_task_args,
          sweep_task};
}

}  // namespace hands::tools
