# The bench programs' standard output is valid JSON (label perf). nlohmann-json is header-only.
add_executable(test_bench_json test_bench_json.cpp)
target_link_libraries(test_bench_json PRIVATE GTest::gtest_main hands_options)
target_compile_definitions(test_bench_json PRIVATE
  BENCH_RENDER="$<TARGET_FILE:bench_render>" BENCH_PHYSICS="$<TARGET_FILE:bench_physics>"
  BENCH_STEP="$<TARGET_FILE:bench_step>" BENCH_KERNELS="$<TARGET_FILE:bench_kernels>"
  BENCH_UPDATE="$<TARGET_FILE:bench_update>")
add_dependencies(test_bench_json bench_render bench_physics bench_step bench_kernels bench_update)
gtest_discover_tests(test_bench_json DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS perf)
