hands_test(test_cli SOURCES test_cli.cpp LIBS hands::core)
target_compile_definitions(test_cli PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_cli hands)

# What the agent sees: the views of the real scene, checked on pixels.
hands_test(test_views SOURCES test_views.cpp LIBS hands::envs hands::render)

hands_test(test_train SOURCES test_train.cpp LIBS hands_tools_lib)

# The learning test (minutes, not seconds): 3+p learns reduced reach-hard from pixels, p cannot.
hands_test(test_learning SOURCES test_learning.cpp LIBS hands_tools_lib hands::core)
