fathom_module(NAME fathom_slam_feature
  SOURCES orb.cc stereo_matcher.cc stereo_front_end.cc
  DEPS fathom_slam_base opencv_core opencv_imgproc Threads::Threads)
fathom_test(NAME orb_test SOURCES orb_test.cc DEPS fathom_slam_feature opencv_imgcodecs)
fathom_test(NAME stereo_matcher_test SOURCES stereo_matcher_test.cc
  DEPS fathom_slam_feature opencv_imgcodecs)
# The hot path of the tracker: let the compiler vectorise the orientation and SAD loops too.
target_compile_options(fathom_slam_feature PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
