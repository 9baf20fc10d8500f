# Keyframes, map points, observations, covisibility graph and map diffs; map files (.fmap).
fathom_module(NAME fathom_slam_map
  SOURCES map.cc map_io.cc
  DEPS fathom_slam_base fathom_slam_feature Eigen3::Eigen)
fathom_test(NAME map_test SOURCES map_test.cc DEPS fathom_slam_map)
fathom_test(NAME map_io_test SOURCES map_io_test.cc DEPS fathom_slam_map)
