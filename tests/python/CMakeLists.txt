# The Python module's pytest suite (issue 29), on the build tree's package and `hands` binary.
add_test(NAME python_module
         COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_hands.py)
set_tests_properties(python_module PROPERTIES
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;HANDS_BINARY=$<TARGET_FILE:hands>"
  LABELS python TIMEOUT 300)
