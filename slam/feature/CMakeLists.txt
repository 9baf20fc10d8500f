fathom_module(NAME fathom_slam_feature
  SOURCES orb.cc fast.cc fast_avx2.cc fast_avx512.cc stereo_matcher.cc stereo_front_end.cc
  DEPS fathom_slam_base opencv_core opencv_imgproc Threads::Threads)
fathom_test(NAME orb_test SOURCES orb_test.cc DEPS fathom_slam_feature opencv_imgcodecs)
fathom_test(NAME stereo_matcher_test SOURCES stereo_matcher_test.cc
  DEPS fathom_slam_feature opencv_imgcodecs)
# The hot path of the tracker: let the compiler vectorise the orientation and SAD loops too.
target_compile_options(fathom_slam_feature PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
# FAST has AVX2 and AVX-512 kernels on x86-64 (the widest the CPU has is picked at run time);
# fast_avx2.cc and fast_avx512.cc are the only files built with those instruction sets.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set_source_files_properties(fast_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2"
                              COMPILE_DEFINITIONS FATHOM_FAST_AVX2)
  set_source_files_properties(fast_avx512.cc PROPERTIES
    # GCC 12 reports its own _mm256_undefined_si256() inside the AVX-512 headers as uninitialised.
    COMPILE_OPTIONS "-mavx2;-mfma;-mf16c;-mavx512f;-mavx512bw;-mavx512dq;-mavx512vl;-mavx512cd;-Wno-maybe-uninitialized"
    COMPILE_DEFINITIONS FATHOM_FAST_AVX512)
endif()
