# Pose-only optimisation (hand-written on Eigen) and local bundle adjustment (Ceres).
fathom_module(NAME fathom_slam_optimize
  SOURCES pose_optimizer.cc local_ba.cc
  DEPS fathom_slam_base Eigen3::Eigen
  PRIVATE_DEPS Ceres::ceres)
fathom_test(NAME pose_optimizer_test SOURCES pose_optimizer_test.cc DEPS fathom_slam_optimize)
fathom_test(NAME local_ba_test SOURCES local_ba_test.cc DEPS fathom_slam_optimize)
