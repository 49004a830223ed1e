# The Python module `hands` (issue 29): a package directory in the build tree,
# ${PROJECT_BINARY_DIR}/python/hands/, holding the compiled _hands and a copy of hands/*.py, so
# `PYTHONPATH=build/release/python python3 -c "import hands"` works from the build tree.
pybind11_add_module(_hands MODULE module.cpp)
target_link_libraries(_hands PRIVATE hands_tools_lib hands::envs hands::render hands::learn hands::core
  hands_options)
set_target_properties(_hands PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python/hands)
set(HANDS_PY_SOURCES hands/__init__.py)
foreach(_f IN LISTS HANDS_PY_SOURCES)
  configure_file(${_f} ${PROJECT_BINARY_DIR}/python/${_f} COPYONLY)
endforeach()
