# The daemon's own logic: survey state machine, system monitor, the tracking pipeline shared
# with `fathom replay`, and the Daemon that wires capture → SLAM → guidance → survey → web.
fathom_module(NAME fathom_firmware_daemon
  SOURCES survey_state.cc system_monitor.cc tracking_pipeline.cc daemon_stats.cc map_mirror.cc
          control_path.cc survey_recorder.cc survey_saving.cc tracking_loop.cc housekeeping.cc daemon.cc
  DEPS fathom_firmware_app fathom_slam_track fathom_slam_feature fathom_slam_camera
       fathom_firmware_survey nlohmann_json::nlohmann_json
  PRIVATE_DEPS fathom_drivers_camera_factory fathom_drivers_gpio fathom_firmware_guidance
       fathom_firmware_web PkgConfig::SYSTEMD spdlog::spdlog
       opencv_imgcodecs opencv_imgproc Threads::Threads)
fathom_test(NAME survey_state_test SOURCES survey_state_test.cc DEPS fathom_firmware_daemon)
fathom_test(NAME system_monitor_test SOURCES system_monitor_test.cc DEPS fathom_firmware_daemon)
fathom_test(NAME command_queue_test SOURCES command_queue_test.cc DEPS fathom_firmware_daemon)
