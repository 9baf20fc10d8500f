# StereoSource over two V4L2 capture devices (Linux kernel headers only; always built on Linux).
fathom_module(NAME fathom_drivers_v4l2
  SOURCES v4l2_format.cc v4l2_source.cc
  DEPS fathom_drivers_camera fathom_drivers_pairing
  PRIVATE_DEPS Threads::Threads)

fathom_test(NAME v4l2_format_test SOURCES v4l2_format_test.cc DEPS fathom_drivers_v4l2)
if(FATHOM_BUILD_TESTS)
  # Its own main: exits 77 when the two devices are absent.
  add_executable(drivers_camera_v4l2_v4l2_device_test v4l2_device_test.cc)
  set_target_properties(drivers_camera_v4l2_v4l2_device_test PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(drivers_camera_v4l2_v4l2_device_test PRIVATE fathom_drivers_v4l2
    GTest::gtest)
  fathom_apply_warnings(drivers_camera_v4l2_v4l2_device_test)
  add_test(NAME drivers/camera/v4l2/v4l2_device_test COMMAND drivers_camera_v4l2_v4l2_device_test)
  set_tests_properties(drivers/camera/v4l2/v4l2_device_test PROPERTIES SKIP_RETURN_CODE 77
    TIMEOUT 120 LABELS device)
endif()
