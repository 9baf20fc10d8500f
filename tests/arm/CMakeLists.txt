# The front end's output on fixed real pairs, for the x86-64 vs aarch64 comparison of
# toolchain/test-arm.sh (`make test-arm`); on its own it checks determinism.
fathom_test(NAME frontend_digest_test SOURCES frontend_digest_test.cc
  DEPS fathom_slam_feature opencv_imgcodecs opencv_imgproc)
