add_library(hands_envs task.cpp batch.cpp tasks/registry.cpp tasks/button_press.cpp
  tasks/handle_press_side.cpp tasks/soccer.cpp tasks/peg.cpp tasks/peg_insert_side.cpp
  tasks/reach_hard.cpp tasks/peg_insert_side_hard.cpp tasks/cube_grasp.cpp tasks/cube_textures.cpp)
add_library(hands::envs ALIAS hands_envs)
target_include_directories(hands_envs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(hands_envs PUBLIC hands::core mujoco::mujoco TBB::tbb PRIVATE hands_options)
target_compile_definitions(hands_envs PRIVATE HANDS_ASSET_DIR="${HANDS_ASSET_DIR}")
