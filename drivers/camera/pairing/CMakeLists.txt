# Pairing of free-running stereo buffers by sensor timestamp, and the assembly of those pairs
# into StereoFrames (shared by the libcamera and V4L2 backends).
fathom_module(NAME fathom_drivers_pairing
  SOURCES timestamp_pairer.cc free_running_assembler.cc
  DEPS fathom_drivers_camera
  PRIVATE_DEPS opencv_imgproc)

fathom_test(NAME timestamp_pairer_test SOURCES timestamp_pairer_test.cc
            DEPS fathom_drivers_pairing)
fathom_test(NAME free_running_assembler_test SOURCES free_running_assembler_test.cc
            DEPS fathom_drivers_pairing)

fathom_benchmark(NAME pairing_bench SOURCES pairing_bench.cc DEPS fathom_drivers_pairing)
