# The replay capture backend: EuRoC/ASL and KITTI odometry folders played as a StereoSource.
fathom_module(NAME fathom_drivers_replay
  SOURCES dataset_reader.cc ground_truth.cc png_decoder.cc replay_source.cc
  DEPS fathom_drivers_camera fathom_slam_camera opencv_core
  PRIVATE_DEPS opencv_imgcodecs spdlog::spdlog PkgConfig::LIBDEFLATE yaml-cpp)
fathom_test(NAME png_decoder_test SOURCES png_decoder_test.cc
  DEPS fathom_drivers_replay opencv_imgcodecs opencv_imgproc PkgConfig::LIBDEFLATE)
fathom_test(NAME replay_source_test SOURCES replay_source_test.cc
  DEPS fathom_drivers_replay opencv_imgcodecs)
fathom_benchmark(NAME replay_bench SOURCES replay_bench.cc
  DEPS fathom_drivers_replay opencv_imgcodecs opencv_imgproc spdlog::spdlog)
fathom_test(NAME published_datasets_test SOURCES published_datasets_test.cc
  DEPS fathom_drivers_replay opencv_imgcodecs)
