# render: OSMesa contexts, the tiled atlas renderer, the one-image-at-a-time baseline, PNG grids.
add_library(hands_render atlas.cpp context.cpp cull.cpp image_renderer.cpp)
add_library(hands::render ALIAS hands_render)
target_link_libraries(hands_render PUBLIC hands::core mujoco::mujoco PkgConfig::OSMESA TBB::tbb
  PRIVATE hands_options)

# Debian's mujoco config lists /usr/include/libqhull_r/, which does not exist unless libqhull-dev is
# installed, and CMake refuses imported targets with missing include paths. Drop missing paths
# (idempotent; belongs at top level if the lead prefers).
get_target_property(_mujoco_inc mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
set(_mujoco_inc_ok "")
foreach(_dir IN LISTS _mujoco_inc)
  if(EXISTS "${_dir}")
    list(APPEND _mujoco_inc_ok "${_dir}")
  endif()
endforeach()
set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_mujoco_inc_ok}")
