# Survey integration tests: crash safety under kill -9, and the exports read by real COLMAP.
fathom_test(NAME crash_safety_test SOURCES crash_safety_test.cc
  DEPS fathom_firmware_survey opencv_imgcodecs nlohmann_json::nlohmann_json TIMEOUT 120)
fathom_test(NAME colmap_export_test SOURCES colmap_export_test.cc
  DEPS fathom_firmware_survey fathom_drivers_replay TIMEOUT 240)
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
# fathomd on the replay backend and `fathom replay` survey the same dataset: the same files
# (firmware/daemon/survey_recorder.h), on the slam_tunnel fixture.
if(TARGET fathom AND TARGET fathomd AND FATHOM_BUILD_TESTS)
  fathom_test(NAME live_replay_survey_test SOURCES live_replay_survey_test.cc
    DEPS fathom_firmware_survey nlohmann_json::nlohmann_json Boost::headers Threads::Threads
    TIMEOUT 400)
  target_compile_definitions(tests_survey_live_replay_survey_test PRIVATE
    FATHOM_FIXTURE_DIR="${CMAKE_BINARY_DIR}/fixtures/slam_tunnel_752x480")
  add_dependencies(tests_survey_live_replay_survey_test fathom fathomd)
  # Disabled from 3e1f846 (the two runs diverged at frame 137 of the tunnel after the rebase onto
  # 60df9ee); on be45252 it passed 3 runs of 3 (44-45 s each), so it runs again.
  set_tests_properties(tests/survey/live_replay_survey_test PROPERTIES FIXTURES_REQUIRED slam_tunnel)
endif()
# The sparse cloud against the rendered scenes' true surfaces, before and after the export
# filter (firmware/survey/sparse_filter.h): renders facade, seabed and tunnel (fixtures
# sparse_<scene>, reused when unchanged) and replays them.
if(TARGET fathom AND TARGET fathom_drivers_virtual_render AND FATHOM_BUILD_TESTS)
  fathom_test(NAME sparse_accuracy_test SOURCES sparse_accuracy_test.cc
    DEPS fathom_firmware_survey fathom_drivers_virtual_render fathom_tests_eval TIMEOUT 1500)
  target_compile_definitions(tests_survey_sparse_accuracy_test PRIVATE FATHOM_BIN="$<TARGET_FILE:fathom>")
  add_dependencies(tests_survey_sparse_accuracy_test fathom)
endif()
# The quick-look's height map against the rendered facade's and seabed's true geometry
# (firmware/quicklook; fixtures quicklook_<scene>, reused when unchanged); reads height.tif back
# through Debian's gdal-bin.
if(TARGET fathom AND TARGET fathom_firmware_quicklook AND TARGET fathom_drivers_virtual_render
   AND FATHOM_BUILD_TESTS)
  fathom_test(NAME quicklook_accuracy_test SOURCES quicklook_accuracy_test.cc
    DEPS fathom_firmware_quicklook fathom_firmware_survey fathom_drivers_virtual_render
         fathom_tests_eval nlohmann_json::nlohmann_json TIMEOUT 600)
  target_compile_definitions(tests_survey_quicklook_accuracy_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>")
  add_dependencies(tests_survey_quicklook_accuracy_test fathom)
endif()
# make bench-photogrammetry (not a test): smart against timed 1 Hz capture on rendered surveys,
# COLMAP triangulation and rig bundle adjustment, points against the true surfaces.
if(TARGET fathom AND TARGET fathom_drivers_virtual_render)
  add_executable(photogrammetry_bench photogrammetry_bench.cc)
  target_link_libraries(photogrammetry_bench PRIVATE fathom_firmware_survey
    fathom_drivers_virtual_render fathom_tests_eval)
  fathom_apply_warnings(photogrammetry_bench)
  add_dependencies(photogrammetry_bench fathom)
endif()
