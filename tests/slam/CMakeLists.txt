# SLAM end to end: `fathom replay` on a rendered sequence (fixture rendered at test time).
if(TARGET fathom AND FATHOM_BUILD_TESTS)
  set(slam_fixture ${CMAKE_BINARY_DIR}/fixtures/slam_tunnel_752x480)
  add_test(NAME tests/slam/render_tunnel_fixture
    COMMAND fathom render tunnel --out ${slam_fixture} --frames 150 --width 752 --height 480
            --if-changed --quiet)
  set_tests_properties(tests/slam/render_tunnel_fixture PROPERTIES
    FIXTURES_SETUP slam_tunnel TIMEOUT 300)
  fathom_test(NAME replay_accuracy_test SOURCES replay_accuracy_test.cc
    DEPS fathom_tests_eval TIMEOUT 240)
  target_compile_definitions(tests_slam_replay_accuracy_test PRIVATE
    FATHOM_BIN="$<TARGET_FILE:fathom>" FATHOM_FIXTURE_DIR="${slam_fixture}"
    FATHOM_ATE_BOUND_PERCENT=0.06 FATHOM_SCALE_BOUND_PERCENT=0.15)
  add_dependencies(tests_slam_replay_accuracy_test fathom)
  set_tests_properties(tests/slam/replay_accuracy_test PROPERTIES FIXTURES_REQUIRED slam_tunnel)
endif()
