cmake_minimum_required(VERSION 3.25)
project(hands VERSION 0.1.0 LANGUAGES CXX)

# Everything is C++20; no global -march: ISA-specific kernels set their own flags per file.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(HANDS_WERROR "Treat warnings in project code as errors" ON)
option(HANDS_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(HANDS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(HANDS_BUILD_BENCH "Build the Google Benchmark programs" ON)
# The Python module (python/, `import hands`): on when pybind11 and Python's headers are found.
option(HANDS_BUILD_PYTHON "Build the Python module when pybind11 is found" ON)

find_package(mujoco 2.2 REQUIRED)
# Debian's mujoco config lists /usr/include/libqhull_r/, which exists only with libqhull-dev, and
# CMake refuses imported targets with missing include paths: keep the paths that exist.
get_target_property(_mujoco_inc mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
set(_mujoco_inc_ok "")
foreach(_dir IN LISTS _mujoco_inc)
  if(EXISTS "${_dir}")
    list(APPEND _mujoco_inc_ok "${_dir}")
  endif()
endforeach()
set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_mujoco_inc_ok}")
find_package(TBB REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
# Figures: PLplot's C++ API (plstream) and its C core; PNG/SVG come from plplot-driver-cairo,
# loaded at run time (core/plot.cpp checks that it is there).
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot-c++ plplot)

# Warnings (and sanitizers) for project targets only, never for third-party headers.
add_library(hands_options INTERFACE)
target_compile_options(hands_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
  -Wno-sign-conversion $<$<BOOL:${HANDS_WERROR}>:-Werror>)
if(HANDS_SANITIZE)
  target_compile_options(hands_options INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  target_link_options(hands_options INTERFACE -fsanitize=address,undefined)
endif()

# Where the MJCF assets live: the build tree uses the source copy directly.
set(HANDS_ASSET_DIR "${CMAKE_CURRENT_SOURCE_DIR}/envs/assets")

# The Python module needs the interpreter Debian's python3-numpy / python3-pybind11 belong to
# (/usr/bin/python3), not whichever python3 is first on PATH; a -DPython3_EXECUTABLE wins.
set(HANDS_PYTHON OFF)
if(HANDS_BUILD_PYTHON AND HANDS_SANITIZE)
  # An ASan-instrumented module cannot load into Debian's uninstrumented interpreter.
  message(STATUS "hands: the Python module is not built with HANDS_SANITIZE")
elseif(HANDS_BUILD_PYTHON)
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The interpreter the Python module is built for")
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module)
  if(Python3_FOUND)
    find_package(pybind11 2.10 CONFIG)
  endif()
  if(Python3_FOUND AND pybind11_FOUND)
    set(HANDS_PYTHON ON)
  else()
    message(STATUS "hands: the Python module is not built (needs python3-dev and pybind11-dev)")
  endif()
endif()

add_subdirectory(core)
add_subdirectory(envs)
add_subdirectory(render)
add_subdirectory(learn)
add_subdirectory(tools)
if(HANDS_PYTHON)
  # The module is a shared object that links the static libraries: they are compiled as PIC.
  # -fno-semantic-interposition: nothing interposes these libraries' functions, so GCC may inline
  # them as it does without -fPIC (measured: docs/python.md, "PIC").
  set(_hands_libs hands_core hands_envs hands_render hands_learn hands_tools_lib)
  set_target_properties(${_hands_libs} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  foreach(_lib IN LISTS _hands_libs)
    target_compile_options(${_lib} PRIVATE -fno-semantic-interposition)
  endforeach()
  add_subdirectory(python)
endif()
if(HANDS_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(HANDS_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
