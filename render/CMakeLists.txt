# render: OSMesa contexts, the tiled atlas renderer, the one-image-at-a-time baseline, PNG grids.
add_library(hands_render atlas.cpp context.cpp cull.cpp image_renderer.cpp lod.cpp)
add_library(hands::render ALIAS hands_render)
target_link_libraries(hands_render PUBLIC hands::core mujoco::mujoco PkgConfig::OSMESA TBB::tbb
  PRIVATE hands_options)

