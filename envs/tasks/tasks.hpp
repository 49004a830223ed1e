// Constructors of the task files in this folder; the registry (registry.cpp) maps names to them.
#pragma once
#include <memory>

#include "envs/task.hpp"

namespace hands::envs {

std::unique_ptr<Task> make_button_press();
std::unique_ptr<Task> make_handle_press_side();
std::unique_ptr<Task> make_soccer();
std::unique_ptr<Task> make_peg_insert_side();
std::unique_ptr<Task> make_peg_insert_side_rot_gripper();
std::unique_ptr<Task> make_peg_insert_side_rot_peg();
std::unique_ptr<Task> make_reach_hard();
std::unique_ptr<Task> make_peg_insert_side_hard();
std::unique_ptr<Task> make_cube_grasp();

}  // namespace hands::envs
