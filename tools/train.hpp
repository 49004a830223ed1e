// The DrQ-v2 training loop behind `hands train`: a batch of envs acting (uniform random actions
// for the seed frames, then the agent's noisy policy), every frame rendered into the replay, one
// update per 2 agent steps counted over all envs, evaluation on the 20 fixed train and 20 fixed
// test layouts with the mean action, CSV logs, checkpoints (every K frames and on SIGINT/SIGTERM)
// and exact resume.
#pragma once
#include <string>

#include "core/args.hpp"

namespace hands::tools {

// The keys of `hands train`.
Args train_args();

// Runs (or resumes) a training run; returns the process exit code (0 done, 130/143 when stopped by
// SIGINT/SIGTERM after writing a checkpoint).
int train(const Args& args);

}  // namespace hands::tools
