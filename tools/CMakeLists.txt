add_library(hands_tools_lib STATIC cameras.cpp common.cpp commands.cpp cmd_run.cpp cmd_render.cpp
  cmd_tasks.cpp cmd_expert.cpp cmd_demos.cpp cmd_train.cpp train.cpp dagger.cpp cmd_export.cpp cmd_plot.cpp cmd_report.cpp interchange.cpp
  sweep.cpp cmd_sweep.cpp cmd_perf.cpp perf_suite.cpp perf_stats.cpp)
target_include_directories(hands_tools_lib PUBLIC ${PROJECT_SOURCE_DIR})
# Sweep files are TOML (Debian libtomlplusplus-dev).
find_package(tomlplusplus 3 REQUIRED)
target_link_libraries(hands_tools_lib PUBLIC hands::envs hands::render hands::learn hands::core
  PRIVATE tomlplusplus::tomlplusplus hands_options)
# `hands perf run` records the source tree's git revision.
target_compile_definitions(hands_tools_lib PRIVATE HANDS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(hands hands.cpp)
target_link_libraries(hands PRIVATE hands_tools_lib hands_options)
set_target_properties(hands PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
