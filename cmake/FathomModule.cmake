# Helpers that keep every module's CMakeLists.txt short and uniform.
#
# fathom_module(NAME fathom_slam_camera SOURCES a.cc b.cc DEPS fathom_slam_base [PRIVATE_DEPS ...])
#   One static library per module. Headers are included by their path from the repository
#   root ("slam/camera/camera_model.h"), so the root is the public include directory.
# fathom_test(NAME camera_model_test SOURCES camera_model_test.cc DEPS fathom_slam_camera
#             [LABELS ...] [TIMEOUT s])
#   One GoogleTest binary; ctest name "<module path>/<NAME>" (e.g. slam/camera/camera_model_test).
#   Exit code 77 marks a skipped test (hardware absent), see docs/development.md.
# fathom_benchmark(NAME feature_bench SOURCES ... DEPS ...)
#   A Google Benchmark binary in build/bin; run by `make bench`, never by `make test`.

set(FATHOM_WARNINGS -Wall -Wextra -Wpedantic)

function(fathom_apply_warnings target)
  target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${FATHOM_WARNINGS}>)
  if(FATHOM_WERROR)
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Werror>)
  endif()
endfunction()

function(fathom_module)
  cmake_parse_arguments(M "" "NAME" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${M_NAME} STATIC ${M_SOURCES})
  target_include_directories(${M_NAME} PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
  target_link_libraries(${M_NAME} PUBLIC ${M_DEPS} PRIVATE ${M_PRIVATE_DEPS})
  fathom_apply_warnings(${M_NAME})
endfunction()

function(fathom_test)
  if(NOT FATHOM_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(T "" "NAME;TIMEOUT" "SOURCES;DEPS;LABELS" ${ARGN})
  file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  string(REPLACE "/" "_" prefix "${rel}")
  set(exe ${prefix}_${T_NAME})
  add_executable(${exe} ${T_SOURCES})
  set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(${exe} PRIVATE ${T_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${exe} PRIVATE
    FATHOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FATHOM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  fathom_apply_warnings(${exe})
  add_test(NAME ${rel}/${T_NAME} COMMAND ${exe} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  if(CMAKE_CROSSCOMPILING_EMULATOR)  # qemu-aarch64 (make test-arm): 10-30x slower than native
    math(EXPR T_TIMEOUT "${T_TIMEOUT} * 10")
  endif()
  set_tests_properties(${rel}/${T_NAME} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT ${T_TIMEOUT}
                       LABELS "${T_LABELS}")
endfunction()

function(fathom_benchmark)
  if(NOT FATHOM_BUILD_BENCHMARKS)
    return()
  endif()
  cmake_parse_arguments(B "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${B_NAME} ${B_SOURCES})
  target_link_libraries(${B_NAME} PRIVATE ${B_DEPS} benchmark::benchmark)
  target_compile_definitions(${B_NAME} PRIVATE
    FATHOM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FATHOM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  fathom_apply_warnings(${B_NAME})
  set_property(GLOBAL APPEND PROPERTY FATHOM_BENCHMARKS ${B_NAME})
endfunction()
