// Studies: a sweep file (TOML) expanded to numbered `hands train` runs, and the layout of the sweep
// directory both launchers (local processes, a Slurm job array) and `hands report` share.
//
// A sweep file:
//
//   name = "table2"              # required; the default directory is runs/<name>
//   seeds = [1, 2, 3]            # required, non-empty: the `seed` key of every grid cell
//   [train]                      # optional: `hands train` keys every run gets
//   frames = 2000000
//   [grid]                       # optional: axes, each a non-empty list of one train key's values
//   task = ["button-press", "soccer"]
//   agent = ["h+p", "3+p"]
//   [launch]                     # optional: defaults of `hands sweep` keys (jobs, time, ...)
//   jobs = 8
//
// Expansion order (stable, documented in README "Running a study"): the grid axes in the order
// their lines appear in the file, the first axis varying slowest, then the seeds fastest; run
// index = position in that order, from 0. So table2's run 0 is (task 1, agent 1, seed 1), run 1
// (task 1, agent 1, seed 2), run 3 (task 1, agent 2, seed 1).
//
// The sweep directory:
//   sweep.toml         the file the sweep was made from (a copy)
//   sweep.json         the run table: {"name", "file", "axes": [key...], "seeds": [...],
//                      "runs": [{"index", "dir", "task", "agent", "seed", "keys": {key: value}}]}
//                      (`keys`: every key the file sets for that run, values as strings)
//   runs.csv           the same table flat: index,dir,task,agent,seed,<other axes...>
//   runs/<index>/      that run's `hands train` run directory, plus
//                        attempts.log  one `start ...` and one `end ...` line per attempt
//                        DONE          written last, when the run finished (exit 0)
//                        FAILED        the error of the last attempt (removed on the next start)
//   logs/              local_<index>.out (local backend), <array job>_<index>.out (Slurm)
//   sbatch.sh          the Slurm array script (backend=slurm), slurm_jobs.txt its job ids
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "core/args.hpp"

namespace hands::tools {

struct SweepValue {
  std::string key, value;
  int line = 0;  // where the value is written in the sweep file
};

struct SweepRun {
  int index = 0;
  std::vector<SweepValue> keys;  // fixed keys, then the axes' values, then seed
  const std::string* find(const std::string& key) const;
};

struct Sweep {
  std::string name, file;
  std::vector<std::string> axes;    // grid keys in expansion order
  std::vector<std::string> seeds;
  std::vector<SweepValue> launch;   // [launch] table
  std::vector<SweepRun> runs;
};

// Reads and expands a sweep file; every run's keys are checked the way `hands train` checks them.
// Throws ArgError "FILE:LINE: KEY: what" on an unknown key, a bad value, an empty grid or seeds
// list, a key the sweep sets itself (run_dir, resume, halt_at, threads, seed) or a TOML error.
Sweep load_sweep(const std::string& path);

// The `hands train` arguments of one run, in `run_dir`.
Args sweep_run_args(const SweepRun& run, const std::string& run_dir);

// sweep.json's text for a sweep, and a sweep back from it (file, axes, seeds and runs; lines 0).
std::string sweep_json(const Sweep& sweep);
Sweep parse_sweep_json(const std::string& text, const std::string& where);

// `hands sweep`, `hands sweep status`, `hands sweep-task`.
Args sweep_args();
int sweep(const Args& args);
Args sweep_status_args();
int sweep_status(const Args& args);
Args sweep_task_args();
int sweep_task(const Args& args);

}  // namespace hands::tools
