# StereoSource over two libcamera cameras; only when the build host has libcamera (pkg-config).
if(NOT TARGET PkgConfig::LIBCAMERA)
  message(STATUS "libcamera not found: fathom_drivers_libcamera is not built")
  return()
endif()

fathom_module(NAME fathom_drivers_libcamera
  SOURCES libcamera_util.cc libcamera_source.cc
  DEPS fathom_drivers_camera fathom_drivers_pairing
  PRIVATE_DEPS PkgConfig::LIBCAMERA Threads::Threads)

fathom_test(NAME libcamera_util_test SOURCES libcamera_util_test.cc DEPS fathom_drivers_libcamera)
if(FATHOM_BUILD_TESTS)
  # Its own main: exits 77 when libcamera finds fewer than two cameras.
  add_executable(drivers_camera_libcamera_libcamera_device_test libcamera_device_test.cc)
  set_target_properties(drivers_camera_libcamera_libcamera_device_test PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(drivers_camera_libcamera_libcamera_device_test PRIVATE
    fathom_drivers_libcamera PkgConfig::LIBCAMERA GTest::gtest)
  fathom_apply_warnings(drivers_camera_libcamera_libcamera_device_test)
  add_test(NAME drivers/camera/libcamera/libcamera_device_test
           COMMAND drivers_camera_libcamera_libcamera_device_test)
  set_tests_properties(drivers/camera/libcamera/libcamera_device_test PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 120 LABELS device)
endif()
