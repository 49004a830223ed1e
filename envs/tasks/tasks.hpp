// Constructors of the task files in this folder; the registry (registry.cpp) maps names to them.
#pragma once
#include <memory>

#include "envs/task.hpp"

namespace hands::envs {

std::unique_ptr<Task> make_button_press();

}  // namespace hands::envs
