include(GoogleTest)

# Every test's temporary files (std::filesystem::temp_directory_path(), i.e. $TMPDIR) go to a
# directory of this build tree, so that two trees testing at once never share a fixed /tmp name.
set(HANDS_TEST_TMPDIR "${CMAKE_BINARY_DIR}/test-tmp")
file(MAKE_DIRECTORY "${HANDS_TEST_TMPDIR}")
set(HANDS_TEST_ENV "TMPDIR=${HANDS_TEST_TMPDIR}")

# hands_test(NAME src... LIBS lib...): one GoogleTest executable registered with ctest.
function(hands_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main hands_options)
  target_compile_definitions(${name} PRIVATE HANDS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 ENVIRONMENT "${HANDS_TEST_ENV}")
endfunction()

add_subdirectory(core)
add_subdirectory(envs)
add_subdirectory(render)
add_subdirectory(learn)
add_subdirectory(tools)
if(HANDS_BUILD_BENCH)
  add_subdirectory(bench)
endif()
