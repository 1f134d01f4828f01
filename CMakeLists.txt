cmake_minimum_required(VERSION 3.18)

# The version has one home, pyproject.toml; everything else (the native module, the VDB metadata, the
# add-on zip's name) reads it from there.
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _pyproject)
string(REGEX MATCH "\nversion = \"([0-9]+\\.[0-9]+\\.[0-9]+)\"" _ "${_pyproject}")
if(NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "no 'version = \"X.Y.Z\"' line in pyproject.toml")
endif()
project(snowbuild VERSION ${CMAKE_MATCH_1} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SNOWBUILD_TESTS "Build the C++ unit tests" ON)
option(SNOWBUILD_BENCHMARKS "Build the Google Benchmark micro-benchmarks" ON)

# Where the importable Python package is assembled: PYTHONPATH=<build>/python.
set(SNOWBUILD_PYTHON_DIR "${CMAKE_BINARY_DIR}/python")

enable_testing()
add_subdirectory(native)
add_subdirectory(addon)
