# Survey integration tests: crash safety under kill -9, and the exports read by real COLMAP.
fathom_test(NAME crash_safety_test SOURCES crash_safety_test.cc
  DEPS fathom_firmware_survey opencv_imgcodecs nlohmann_json::nlohmann_json TIMEOUT 120)
fathom_test(NAME colmap_export_test SOURCES colmap_export_test.cc
  DEPS fathom_firmware_survey TIMEOUT 120)
# Needs the virtual rig's scenes (drivers/virtual).
if(TARGET fathom_drivers_virtual_render)
  fathom_test(NAME smart_capture_test SOURCES smart_capture_test.cc
    DEPS fathom_firmware_guidance fathom_drivers_virtual_render TIMEOUT 200)
  fathom_test(NAME exposure_loop_test SOURCES exposure_loop_test.cc
    DEPS fathom_firmware_guidance fathom_drivers_virtual_render TIMEOUT 200)
endif()
# `fathom replay` writes a survey folder: check, COLMAP export and re-replay of it, on the
# tunnel sequence tests/slam renders (fixture slam_tunnel).
if(TARGET fathom AND FATHOM_BUILD_TESTS)
  fathom_test(NAME replay_survey_test SOURCES replay_survey_test.cc
    DEPS fathom_firmware_survey fathom_slam_camera opencv_imgcodecs nlohmann_json::nlohmann_json
    TIMEOUT 240)
  target_compile_definitions(tests_survey_replay_survey_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>"
    FATHOM_FIXTURE_DIR="${CMAKE_BINARY_DIR}/fixtures/slam_tunnel_752x480")
  add_dependencies(tests_survey_replay_survey_test fathom)
  set_tests_properties(tests/survey/replay_survey_test PROPERTIES FIXTURES_REQUIRED slam_tunnel)
endif()
