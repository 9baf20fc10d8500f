# The stereo front end against real images: Middlebury accuracy tests and benchmarks.
fathom_test(NAME middlebury_test SOURCES middlebury_test.cc npz.cc
  DEPS fathom_slam_feature opencv_imgcodecs opencv_features2d ZLIB::ZLIB)
fathom_benchmark(NAME frontend_bench SOURCES frontend_bench.cc
  DEPS fathom_slam_feature fathom_slam_camera opencv_imgcodecs opencv_features2d)
