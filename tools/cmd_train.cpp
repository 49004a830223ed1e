// `hands train`: see tools/train.hpp.
#include "tools/commands.hpp"
#include "tools/train.hpp"

namespace hands::tools {

Command command_train() {
  return {"train", "train a DrQ-v2 agent (with VIB variants) or a DrQ (SAC) agent and evaluate it on train/test layouts",
          train_args, train};
}

}  // namespace hands::tools
