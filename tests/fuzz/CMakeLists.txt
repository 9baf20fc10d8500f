# Fuzz harnesses of the parsers that read what others wrote (tests/fuzz/README.md).
# With FATHOM_FUZZ (preset "fuzz", clang): one libFuzzer binary per harness, fuzz_<name>
# (`make fuzz`). In every normal build: tests/fuzz/<name>_replay runs the harness on every file
# of corpus/<name>/ (seeds, the inputs fuzzing found, and each crash it found) through
# replay_main.cc, so `make test` replays them with the normal compiler.
set(fuzz_harnesses protocol config calibration fmap png survey_files dataset http)
set(fuzz_deps_protocol fathom_firmware_web)
set(fuzz_deps_config fathom_firmware_app)
set(fuzz_deps_calibration fathom_slam_camera)
set(fuzz_deps_fmap fathom_slam_map)
set(fuzz_deps_png fathom_drivers_replay ZLIB::ZLIB opencv_core)
set(fuzz_deps_survey_files fathom_firmware_survey fathom_drivers_replay)
set(fuzz_deps_dataset fathom_drivers_replay opencv_imgcodecs)
set(fuzz_deps_http fathom_firmware_web)

foreach(h ${fuzz_harnesses})
  if(FATHOM_FUZZ)
    add_executable(fuzz_${h} ${h}_fuzz.cc)
    target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  elseif(FATHOM_BUILD_TESTS)
    add_executable(fuzz_${h} ${h}_fuzz.cc replay_main.cc)
    set_target_properties(fuzz_${h} PROPERTIES OUTPUT_NAME tests_fuzz_${h}_replay
                          RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
    add_test(NAME tests/fuzz/${h}_replay
             COMMAND fuzz_${h} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${h})
    set_tests_properties(tests/fuzz/${h}_replay PROPERTIES TIMEOUT 120 LABELS fuzz)
  else()
    continue()
  endif()
  target_include_directories(fuzz_${h} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fuzz_${h} PRIVATE ${fuzz_deps_${h}})
  fathom_apply_warnings(fuzz_${h})
endforeach()
