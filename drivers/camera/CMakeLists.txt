# The StereoSource interface, buffer pool and counters, the backends (one folder each), and the
# factory that links whichever backends this build has.
fathom_module(NAME fathom_drivers_camera
  SOURCES stereo_source.cc buffer_pool.cc capture_stats.cc
  DEPS fathom_slam_base opencv_core
  PRIVATE_DEPS opencv_imgproc)


# Backends, each in its own folder with its own target (skipped when its library is absent).
foreach(backend aravis replay libcamera v4l2)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${backend}/CMakeLists.txt)
    add_subdirectory(${backend})
  endif()
endforeach()

fathom_module(NAME fathom_drivers_camera_factory
  SOURCES stereo_source_factory.cc
  DEPS fathom_drivers_camera)
foreach(backend aravis replay libcamera v4l2)
  if(TARGET fathom_drivers_${backend})
    string(TOUPPER ${backend} upper)
    target_link_libraries(fathom_drivers_camera_factory PUBLIC fathom_drivers_${backend})
    target_compile_definitions(fathom_drivers_camera_factory PRIVATE FATHOM_HAVE_${upper})
  endif()
endforeach()
fathom_test(NAME stereo_source_test SOURCES stereo_source_test.cc
  DEPS fathom_drivers_camera fathom_drivers_camera_factory opencv_core)
