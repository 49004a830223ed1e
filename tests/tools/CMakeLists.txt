hands_test(test_cli SOURCES test_cli.cpp LIBS hands::core)
target_compile_definitions(test_cli PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_cli hands)

# What the agent sees: the views of the real scene, checked on pixels.
hands_test(test_views SOURCES test_views.cpp LIBS hands::envs hands::render)

hands_test(test_train SOURCES test_train.cpp LIBS hands_tools_lib)

# The learning test (minutes, not seconds): 3+p learns reduced reach-hard from pixels, p cannot.
# Each case runs alone (RUN_SERIAL: both cores for one training run) with a 10-minute limit.
add_executable(test_learning test_learning.cpp)
target_link_libraries(test_learning PRIVATE hands_tools_lib hands::core GTest::gtest_main hands_options)
gtest_discover_tests(test_learning DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE LABELS learning)

# The performance gate (label perf): U test and verdict on fixed samples, `hands perf compare` on
# fixed files, and a tiny interleaved A/A and planted-slowdown run of `hands perf run`.
add_executable(test_perf test_perf.cpp)
target_link_libraries(test_perf PRIVATE hands_tools_lib hands::core GTest::gtest_main hands_options)
target_compile_definitions(test_perf PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_perf hands)
gtest_discover_tests(test_perf DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS perf)
