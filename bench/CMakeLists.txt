# hands_bench(NAME src... LIBS lib...): one Google Benchmark program (JSON with
# --benchmark_format=json or --benchmark_out=FILE).
function(hands_bench name)
  cmake_parse_arguments(B "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${B_SOURCES})
  target_link_libraries(${name} PRIVATE ${B_LIBS} benchmark::benchmark hands_options)
  target_compile_definitions(${name} PRIVATE HANDS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()
hands_bench(bench_render SOURCES bench_render.cpp LIBS hands::render)
hands_bench(bench_physics SOURCES bench_physics.cpp LIBS hands::envs)
hands_bench(bench_step SOURCES bench_step.cpp LIBS hands::envs hands::render)
hands_bench(bench_kernels SOURCES bench_kernels.cpp LIBS hands::learn)
hands_bench(bench_update SOURCES bench_update.cpp LIBS hands_tools_lib hands::learn TBB::tbb)
hands_bench(bench_resnet SOURCES bench_resnet.cpp LIBS hands::learn TBB::tbb)
