include(GoogleTest)

# hands_test(NAME src... LIBS lib...): one GoogleTest executable registered with ctest.
function(hands_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main hands_options)
  target_compile_definitions(${name} PRIVATE HANDS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_subdirectory(core)
add_subdirectory(envs)
add_subdirectory(render)
add_subdirectory(learn)
add_subdirectory(tools)
if(HANDS_BUILD_BENCH)
  add_subdirectory(bench)
endif()
