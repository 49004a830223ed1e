// `hands train`: see tools/train.hpp.
#include "tools/commands.hpp"
#include "tools/train.hpp"

namespace hands::tools {

Command command_train() {
  return {"train", "train a DrQ-v2 agent (with VIB variants), a DrQ (SAC) agent or a DAgger ResNet-18 policy and evaluate it on train/test layouts",
          train_args, train};
}

}  // namespace hands::tools
