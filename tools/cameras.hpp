// Camera lists on the command line: "h,3" or "h,3,3'" ("3p" is the model's name for 3').
#pragma once
#include <mujoco/mujoco.h>

#include <string>
#include <vector>

namespace hands::tools {

// Parses a comma-separated list of camera names for `key`; throws ArgError naming the key.
std::vector<int> parse_cameras(const mjModel* m, const std::string& key, const std::string& list);

}  // namespace hands::tools
