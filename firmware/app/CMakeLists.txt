# fathom (the command-line tool) and fathomd (the daemon).
configure_file(version.h.in ${PROJECT_BINARY_DIR}/generated/firmware/app/version.h @ONLY)

# App code that is not a main (config, subcommands' logic), shared by fathom, fathomd and tests.
fathom_module(NAME fathom_firmware_app
  SOURCES config.cc
  DEPS fathom_slam_base fathom_drivers_camera fathom_firmware_guidance
  PRIVATE_DEPS yaml-cpp)
fathom_test(NAME config_test SOURCES config_test.cc DEPS fathom_firmware_app yaml-cpp)
# The replay's bounded per-stage timing quantiles (duration_histogram.h, header only).
fathom_test(NAME duration_histogram_test SOURCES duration_histogram_test.cc DEPS fathom_firmware_app)

add_executable(fathom fathom_main.cc calib_command.cc calibrate_command.cc)
target_link_libraries(fathom PRIVATE fathom_firmware_app fathom_slam_base fathom_slam_camera
  CLI11::CLI11 spdlog::spdlog)
target_include_directories(fathom PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
fathom_apply_warnings(fathom)
# fathom render: a virtual-rig scene into an EuRoC folder (drivers/virtual, engineer R).
target_sources(fathom PRIVATE render_command.cc)
target_link_libraries(fathom PRIVATE fathom_drivers_virtual_render)
# fathom replay: the whole pipeline offline (replay_command.cc, replay.cc).
target_sources(fathom PRIVATE replay_command.cc replay.cc replay_ate.cc replay_survey.cc)
target_link_libraries(fathom PRIVATE fathom_firmware_daemon fathom_slam_track fathom_slam_feature
  fathom_drivers_replay fathom_tests_eval)
# export colmap|metashape, survey check (engineer G).
target_sources(fathom PRIVATE export_command.cc survey_command.cc report_command.cc)
target_link_libraries(fathom PRIVATE fathom_firmware_survey)
# fathom quicklook: dense height map and orthophoto (firmware/quicklook, needs GDAL).
if(TARGET fathom_firmware_quicklook)
  target_sources(fathom PRIVATE quicklook_command.cc)
  target_link_libraries(fathom PRIVATE fathom_firmware_quicklook)
  set_source_files_properties(fathom_main.cc PROPERTIES COMPILE_DEFINITIONS FATHOM_HAVE_QUICKLOOK)
endif()

# fathom capture: bench check of a rig through the StereoSource factory (engineer K).
target_sources(fathom PRIVATE capture_command.cc token_command.cc)
target_link_libraries(fathom PRIVATE fathom_drivers_camera_factory opencv_imgcodecs fathom_firmware_web)

# Runs the built `fathom calib ...` on tests/fixtures/calib.
fathom_test(NAME calib_command_test SOURCES calib_command_test.cc DEPS fathom_slam_camera)
if(TARGET firmware_app_calib_command_test)
  target_compile_definitions(firmware_app_calib_command_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>")
  add_dependencies(firmware_app_calib_command_test fathom)
endif()

if(FATHOM_BUILD_TESTS)
  # fathom calibrate on opencv-doc's chessboard pairs (engineer C).
  add_test(NAME firmware/app/fathom_calibrate COMMAND fathom calibrate
    --left /usr/share/doc/opencv-doc/examples/data/left[0-9]*.jpg
    --right /usr/share/doc/opencv-doc/examples/data/right[0-9]*.jpg
    --board 9x6 --square 0.025 --out ${CMAKE_CURRENT_BINARY_DIR}/calibrate_rig.yaml)
  set_tests_properties(firmware/app/fathom_calibrate PROPERTIES
    PASS_REGULAR_EXPRESSION "pairs used: 13 of 13.*wrote .*calibrate_rig.yaml")
  add_test(NAME firmware/app/fathom_calibrate_no_board COMMAND fathom calibrate
    --left /usr/lib/python3/dist-packages/skimage/data/brick.png
    --right /usr/lib/python3/dist-packages/skimage/data/brick.png
    --out ${CMAKE_CURRENT_BINARY_DIR}/no_board_rig.yaml)
  set_tests_properties(firmware/app/fathom_calibrate_no_board PROPERTIES WILL_FAIL TRUE)
  add_test(NAME firmware/app/fathom_version COMMAND fathom --version)
  set_tests_properties(firmware/app/fathom_version PROPERTIES
    PASS_REGULAR_EXPRESSION "^fathom ${PROJECT_VERSION}")
endif()

# fathomd: the daemon (firmware/daemon wires the pipeline; this is its main).
add_executable(fathomd fathomd_main.cc)
target_link_libraries(fathomd PRIVATE fathom_firmware_daemon fathom_firmware_app CLI11::CLI11
  spdlog::spdlog)
target_include_directories(fathomd PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
fathom_apply_warnings(fathomd)
if(FATHOM_BUILD_TESTS)
  add_test(NAME firmware/app/fathomd_bad_config COMMAND fathomd --config ${PROJECT_SOURCE_DIR}/tests/fixtures/bad-fathom.yaml)
  set_tests_properties(firmware/app/fathomd_bad_config PROPERTIES
    PASS_REGULAR_EXPRESSION "survey.gsd_min_mm")
endif()

# fathom doctor (the pre-flight check; verdicts in the library, facts gathered by the command)
# and fathom bench (the on-device benchmark): issue 17.
target_sources(fathom_firmware_app PRIVATE doctor_checks.cc)
target_link_libraries(fathom_firmware_app PRIVATE nlohmann_json::nlohmann_json)
target_sources(fathom PRIVATE doctor_command.cc bench_command.cc)
target_link_libraries(fathom PRIVATE nlohmann_json::nlohmann_json)
fathom_test(NAME doctor_checks_test SOURCES doctor_checks_test.cc DEPS fathom_firmware_app)
if(TARGET firmware_app_doctor_checks_test)
  target_link_libraries(firmware_app_doctor_checks_test PRIVATE nlohmann_json::nlohmann_json)
endif()
# The built `fathom doctor` against fathom-virtual-rig (loopback GigE Vision).
if(TARGET fathom-virtual-rig AND TARGET fathom_drivers_aravis_fake)
  fathom_test(NAME doctor_command_test SOURCES doctor_command_test.cc
    DEPS fathom_drivers_aravis_fake TIMEOUT 180)
  if(TARGET firmware_app_doctor_command_test)
    target_compile_definitions(firmware_app_doctor_command_test PRIVATE
      FATHOM_BIN="$<TARGET_FILE:fathom>" FATHOM_VIRTUAL_RIG="$<TARGET_FILE:fathom-virtual-rig>")
    add_dependencies(firmware_app_doctor_command_test fathom fathom-virtual-rig)
    set_tests_properties(firmware/app/doctor_command_test PROPERTIES RESOURCE_LOCK gige)
  endif()
endif()
# Real-time priority and CPU affinity of fathomd's capture and tracking threads (realtime.*).
target_sources(fathom_firmware_app PRIVATE thread_policy.cc)
target_link_libraries(fathom_firmware_app PRIVATE Threads::Threads)
fathom_test(NAME thread_policy_test SOURCES thread_policy_test.cc DEPS fathom_firmware_app
  Threads::Threads)
