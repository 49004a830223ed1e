# The Python module `hands` (issue 29): a package directory in the build tree,
# ${PROJECT_BINARY_DIR}/python/hands/, holding __init__.py (copied) and the compiled _hands module.
pybind11_add_module(_hands MODULE module.cpp)
target_link_libraries(_hands PRIVATE hands_tools_lib hands::envs hands::render hands::learn hands::core hands_options)
set_target_properties(_hands PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python/hands)
