# SLAM end to end: `fathom replay` on a rendered sequence (fixture rendered at test time).
# Loop closing on the synthetic ring corridor (no images: features with exact ground truth).
fathom_test(NAME loop_closing_test SOURCES loop_closing_test.cc DEPS fathom_slam_track
  TIMEOUT 1500)
if(TARGET fathom AND FATHOM_BUILD_TESTS)
  set(slam_fixture ${CMAKE_BINARY_DIR}/fixtures/slam_tunnel_752x480)
  add_test(NAME tests/slam/render_tunnel_fixture
    COMMAND fathom render tunnel --out ${slam_fixture} --frames 150 --width 752 --height 480
            --if-changed --quiet)
  set_tests_properties(tests/slam/render_tunnel_fixture PROPERTIES
    FIXTURES_SETUP slam_tunnel TIMEOUT 300)
  # Fisheye (KB4) rigs at both sizes (`fathom render --fisheye`), tracked through rectification.
  include(${PROJECT_SOURCE_DIR}/tests/fixtures/rendered_datasets.cmake)
  fathom_rendered_dataset(NAME tunnel_fisheye_752x480_150 SCENE tunnel FRAMES 150
    WIDTH 752 HEIGHT 480 FISHEYE)
  fathom_rendered_dataset(NAME tunnel_fisheye_1280x1024_150 SCENE tunnel FRAMES 150
    WIDTH 1280 HEIGHT 1024 FISHEYE)
  fathom_test(NAME replay_accuracy_test SOURCES replay_accuracy_test.cc
    DEPS fathom_tests_eval TIMEOUT 300)
  target_compile_definitions(tests_slam_replay_accuracy_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>" FATHOM_FIXTURE_DIR="${slam_fixture}"
    FATHOM_FISHEYE_752_DIR="${FATHOM_DATASET_tunnel_fisheye_752x480_150}"
    FATHOM_FISHEYE_1280_DIR="${FATHOM_DATASET_tunnel_fisheye_1280x1024_150}"
    FATHOM_ATE_BOUND_PERCENT=0.05 FATHOM_SCALE_BOUND_PERCENT=0.12)
  add_dependencies(tests_slam_replay_accuracy_test fathom)
  set_tests_properties(tests/slam/replay_accuracy_test PROPERTIES FIXTURES_REQUIRED
    "slam_tunnel;dataset_tunnel_fisheye_752x480_150;dataset_tunnel_fisheye_1280x1024_150")
  # The replay command's outputs on a wall seen by a 22° convergent rig (60 pairs, 640x480).
  fathom_rendered_dataset(NAME convergent_wall_640x480_60
    SCENE ${CMAKE_CURRENT_SOURCE_DIR}/convergent_wall.yaml FRAMES 60)
  fathom_rendered_dataset(NAME convergent_wall_still_100  # standing still: 10 us apart
    SCENE ${CMAKE_CURRENT_SOURCE_DIR}/convergent_wall.yaml FRAMES 100 RATE 100000)
  fathom_test(NAME replay_command_test SOURCES replay_command_test.cc
    DEPS fathom_tests_eval fathom_slam_camera opencv_imgcodecs nlohmann_json::nlohmann_json
    TIMEOUT 240)
  target_compile_definitions(tests_slam_replay_command_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>"
    FATHOM_CONVERGENT_DIR="${FATHOM_DATASET_convergent_wall_640x480_60}"
    FATHOM_STILL_DIR="${FATHOM_DATASET_convergent_wall_still_100}")
  add_dependencies(tests_slam_replay_command_test fathom)
  set_tests_properties(tests/slam/replay_command_test PROPERTIES
    FIXTURES_REQUIRED "dataset_convergent_wall_640x480_60;dataset_convergent_wall_still_100")
  # Under water (issue 22): the seabed at 752x480 with each water effect alone and all together,
  # 200 pairs (10 s, three fish: the second fills a quarter of the view), with pixel labels.
  set(water_frames 200)
  foreach(effect clear caustics fish snow attenuation all)
    set(water_args --labels)
    if(effect STREQUAL "caustics" OR effect STREQUAL "all")
      list(APPEND water_args --caustics 1)
    endif()
    if(effect STREQUAL "fish" OR effect STREQUAL "all")
      list(APPEND water_args --fish 3)
    endif()
    if(effect STREQUAL "snow" OR effect STREQUAL "all")
      list(APPEND water_args --snow 0.3 --snow-light 1)
    endif()
    if(effect STREQUAL "attenuation" OR effect STREQUAL "all")
      list(APPEND water_args --attenuation 1)
    endif()
    fathom_rendered_dataset(NAME water_${effect} SCENE seabed FRAMES ${water_frames}
      WIDTH 752 HEIGHT 480 ARGS ${water_args})
    list(APPEND water_fixtures dataset_water_${effect})
  endforeach()
  # RunReplay in process (its sources are the fathom tool's, firmware/app).
  set(replay_sources ${PROJECT_SOURCE_DIR}/firmware/app/replay.cc
    ${PROJECT_SOURCE_DIR}/firmware/app/replay_ate.cc ${PROJECT_SOURCE_DIR}/firmware/app/replay_survey.cc)
  fathom_test(NAME water_tracking_test SOURCES water_tracking_test.cc ${replay_sources}
    DEPS fathom_firmware_app fathom_firmware_daemon fathom_firmware_survey fathom_slam_track
    fathom_slam_feature fathom_drivers_replay fathom_tests_eval opencv_imgcodecs spdlog::spdlog
    TIMEOUT 900)
  target_compile_definitions(tests_slam_water_tracking_test PRIVATE
    FATHOM_FIXTURE_ROOT="${CMAKE_BINARY_DIR}/fixtures" FATHOM_WATER_ATE_BOUND_PERCENT=0.1)
  set_tests_properties(tests/slam/water_tracking_test PROPERTIES
    FIXTURES_REQUIRED "${water_fixtures}")
endif()
