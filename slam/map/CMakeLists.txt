# Keyframes, map points, observations, covisibility graph and map diffs.
fathom_module(NAME fathom_slam_map
  SOURCES map.cc
  DEPS fathom_slam_base Eigen3::Eigen)
fathom_test(NAME map_test SOURCES map_test.cc DEPS fathom_slam_map)
