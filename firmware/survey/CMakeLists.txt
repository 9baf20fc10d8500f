# The survey folder: writer thread, formats and reader, check and repair, COLMAP/Metashape exports.
fathom_module(NAME fathom_firmware_survey
  SOURCES survey_format.cc survey_lock.cc sparse_filter.cc survey_writer.cc synthetic_survey.cc
          exports.cc survey_checksums.cc survey_report.cc
          survey_check.cc survey_poses.cc
  DEPS fathom_firmware_guidance fathom_slam_base fathom_slam_camera nlohmann_json::nlohmann_json
       opencv_core Threads::Threads
  PRIVATE_DEPS fathom_drivers_camera opencv_imgcodecs opencv_imgproc spdlog::spdlog PkgConfig::SQLITE3
       PkgConfig::NETTLE)
target_compile_definitions(fathom_firmware_survey PRIVATE FATHOM_VERSION_STRING="${PROJECT_VERSION}")
fathom_test(NAME survey_writer_test SOURCES survey_writer_test.cc
  DEPS fathom_firmware_survey opencv_imgcodecs)
