fathom_module(NAME fathom_slam_base
  SOURCES image.cc rigid3.cc tracking_state.cc
  DEPS Eigen3::Eigen opencv_core)
fathom_test(NAME rigid3_test SOURCES rigid3_test.cc DEPS fathom_slam_base)
fathom_test(NAME image_test SOURCES image_test.cc DEPS fathom_slam_base)
fathom_test(NAME bounded_queue_test SOURCES bounded_queue_test.cc DEPS fathom_slam_base Threads::Threads)
