fathom_module(NAME fathom_slam_feature
  SOURCES orb.cc fast.cc fast_avx2.cc stereo_matcher.cc stereo_front_end.cc
  DEPS fathom_slam_base opencv_core opencv_imgproc Threads::Threads)
fathom_test(NAME orb_test SOURCES orb_test.cc DEPS fathom_slam_feature opencv_imgcodecs)
fathom_test(NAME stereo_matcher_test SOURCES stereo_matcher_test.cc
  DEPS fathom_slam_feature opencv_imgcodecs)
# The hot path of the tracker: let the compiler vectorise the orientation and SAD loops too.
target_compile_options(fathom_slam_feature PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
# FAST has an AVX2 kernel on x86-64 (picked at run time when the CPU has AVX2); fast_avx2.cc
# is the only file built with -mavx2.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set_source_files_properties(fast_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2"
                              COMPILE_DEFINITIONS FATHOM_FAST_AVX2)
endif()
