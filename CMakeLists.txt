# fathom: firmware of a handheld stereo camera for guided photogrammetry.
cmake_minimum_required(VERSION 3.25)
project(fathom VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# ccache when present (CMake's compiler launcher); presets may set it too.
find_program(FATHOM_CCACHE ccache)
if(FATHOM_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_C_COMPILER_LAUNCHER ${FATHOM_CCACHE})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${FATHOM_CCACHE})
endif()

option(FATHOM_WERROR "Treat warnings as errors (CI)" OFF)
option(FATHOM_BUILD_TESTS "Build the test suites" ON)
option(FATHOM_BUILD_BENCHMARKS "Build the benchmarks" ON)
# libFuzzer binaries of tests/fuzz (preset "fuzz", clang; make fuzz) instead of their replays.
option(FATHOM_FUZZ "Build the libFuzzer harnesses (clang)" OFF)
# Only slam/base, slam/camera, slam/feature and their tests, with only their dependencies: the
# aarch64 build that `make test-arm` runs under qemu (toolchain/test-arm.sh).
option(FATHOM_FRONT_END_ONLY "Build only the stereo front end and its tests" OFF)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

include(cmake/FathomModule.cmake)
include(cmake/FathomDeps.cmake)

if(FATHOM_BUILD_TESTS)
  enable_testing()
endif()

if(FATHOM_FRONT_END_ONLY)
  foreach(dir slam/base slam/camera slam/feature tests/frontend tests/arm)
    add_subdirectory(${dir})
  endforeach()
  return()
endif()

# Dependencies point one way: slam/base <- slam/* <- drivers/* <- firmware/*.
add_subdirectory(slam)
add_subdirectory(drivers)
add_subdirectory(firmware)
# Its CMake files apart from build/ui_web, the bundle, which the bundler replaces whole (the
# install script there would go with it).
add_subdirectory(ui_web ui_web-cmake)
add_subdirectory(tests)

# Install rules and the Debian package (`make deb`), after every target exists.
include(cmake/FathomInstall.cmake)

# The benchmark binaries, for `make bench` (tests/bench/run.sh).
get_property(fathom_benchmarks GLOBAL PROPERTY FATHOM_BENCHMARKS)
list(JOIN fathom_benchmarks "\n" fathom_benchmarks_text)
file(WRITE ${CMAKE_BINARY_DIR}/benchmarks.txt "${fathom_benchmarks_text}\n")
