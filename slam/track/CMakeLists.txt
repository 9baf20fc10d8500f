# Frame tracking, keyframe policy, relocalisation, the local mapping thread and the publisher.
fathom_module(NAME fathom_slam_track
  SOURCES tracker.cc local_mapper.cc stereo_slam.cc anchored_poses.cc
  DEPS fathom_slam_loop fathom_slam_place fathom_slam_match fathom_slam_map fathom_slam_optimize
    fathom_slam_base Threads::Threads
  PRIVATE_DEPS opencv_calib3d)
fathom_test(NAME stereo_slam_test SOURCES stereo_slam_test.cc
  DEPS fathom_slam_track fathom_tests_eval TIMEOUT 300)
fathom_test(NAME tracker_test SOURCES tracker_test.cc DEPS fathom_slam_track TIMEOUT 300)
fathom_benchmark(NAME slam_track_bench SOURCES tracker_bench.cc DEPS fathom_slam_track)
fathom_test(NAME anchored_poses_test SOURCES anchored_poses_test.cc DEPS fathom_slam_track)
