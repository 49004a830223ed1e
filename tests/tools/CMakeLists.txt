hands_test(test_cli SOURCES test_cli.cpp LIBS hands::core)
target_compile_definitions(test_cli PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_cli hands)
hands_test(test_report SOURCES test_report.cpp LIBS hands::core PNG::PNG)
target_compile_definitions(test_report PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_report hands)

# What the agent sees: the views of the real scene, checked on pixels.
hands_test(test_views SOURCES test_views.cpp LIBS hands::envs hands::render)

hands_test(test_train SOURCES test_train.cpp LIBS hands_tools_lib)

# The learning test (minutes, not seconds): 3+p learns reduced reach-hard from pixels, p cannot.
# Each case runs alone (RUN_SERIAL: both cores for one training run) with a 10-minute limit.
add_executable(test_learning test_learning.cpp)
target_link_libraries(test_learning PRIVATE hands_tools_lib hands::core GTest::gtest_main hands_options)
gtest_discover_tests(test_learning DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE LABELS learning)
