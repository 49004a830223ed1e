// The headline performance suite behind `hands perf run`: one fixed list of short benchmarks that
// covers what a user of hands feels, each reporting its raw rate and a normalised figure measured
// against a calibration taken in the same process, next to each timed iteration.
//
// The list (also in README.md "Gating a performance change"; `hands perf run list=true` prints
// it from headline_suite() below, the one place it is defined):
//   physics/mj_step             raw mj_step/s, 1 thread, button-press; vs the 1-thread FMA peak
//   physics/batch               envs::Batch env steps/s, 32 envs, 2 threads; vs raw mj_step of the
//                               same scene on 2 threads (/ frame_skip): the batch's efficiency
//   render/atlas                tiled atlas images/s, 32 envs x (h, 3), 84 x 84; vs the
//                               one-image-at-a-time baseline stepping in turn with it (ratio)
//   step/agent                  physics + atlas frames/s, 32 envs, 2 threads; vs the 2-thread FMA peak
//   kernels/encoder/{fp32,bf16} encoder forward + backward GFLOP/s, batch 32, 2 threads; % of the
//                               fp32 FMA / bf16 peak
//   update/<preset>/{fp32,bf16} DrQ-v2 updates/s for h+p and h+3+p+vib3, batch 32, 2 threads;
//                               % of the rate the update's FLOPs allow at the FMA / bf16 peak
//   train/frames                `hands train` end to end frames/s (h+p, 4 envs, batch 16, 240 frames
//                               incl. setup, updates and the final 1-layout evaluation); vs the
//                               2-thread FMA peak
// Sizes are reduced (batch 32 instead of 256, a few iterations each) so that one repetition of the
// whole suite costs ~25 s of CPU; the gate needs many interleaved repetitions, not long ones.
//
// The calibrations never depend on the code or the settings being compared: the FMA peak is
// always the best fp32 ISA of the CPU (AVX-512 here) and the bf16 peak the best bf16 ISA, whatever
// HANDS_KERNELS picks for the kernels under test, so forcing slower kernels lowers % of peak.
//
// HANDS_PERF_PLANT=name:fraction[,name:fraction...] (a test knob, inert unless set): the named
// benchmark does `fraction` x its own measured CPU time of extra CPU work (spread over its
// threads) inside each timed iteration, i.e. it gets 1/(1+fraction) as fast, for showing what the
// gate detects.
#pragma once
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace hands::tools::perf {

struct Result {
  double rate = 0;         // raw rate (work / timed seconds)
  double normalised = 0;   // median over iterations of rate / adjacent calibration (x scale)
  double calibration = 0;  // median calibration rate
  int64_t iterations = 0;
  double seconds = 0;      // timed seconds
  double cpu_seconds = 0;  // process CPU seconds over the same iterations (all threads)
  std::map<std::string, double> counters;
  std::string label;
};

struct Headline {
  std::string name;
  std::string rate_unit;
  std::string normalised_unit;
  std::string calibration_unit;
  std::string what;
  // Runs once (setup untimed); `plant` is the extra-work fraction (0 = none). Returns false (and
  // `why`) if it cannot run here (e.g. bf16 on a CPU without it).
  std::function<bool(double plant, Result& out, std::string& why)> run;
};

const std::vector<Headline>& headline_suite();

// HANDS_PERF_PLANT parsed and checked against the suite's names (throws ArgError naming the
// problem); empty when unset.
std::map<std::string, double> planted_slowdowns();

}  // namespace hands::tools::perf
