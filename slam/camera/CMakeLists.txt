fathom_module(NAME fathom_slam_camera
  SOURCES camera_model.cc rig.cc rig_io.cc rectification.cc rectification_avx2.cc calibration.cc
  DEPS fathom_slam_base
  PRIVATE_DEPS yaml-cpp opencv_imgproc opencv_imgcodecs opencv_calib3d)
fathom_test(NAME camera_model_test SOURCES camera_model_test.cc DEPS fathom_slam_camera)
fathom_test(NAME rig_io_test SOURCES rig_io_test.cc DEPS fathom_slam_camera)
fathom_test(NAME rectification_test SOURCES rectification_test.cc
  DEPS fathom_slam_camera opencv_imgproc)
fathom_test(NAME calibration_test SOURCES calibration_test.cc DEPS fathom_slam_camera)
# The grey remap kernel (StereoRectifier::RemapGrey) is on the tracking thread's hot path.
set_source_files_properties(rectification.cc PROPERTIES
  COMPILE_OPTIONS $<$<NOT:$<CONFIG:Debug>>:-O3>)
# The remap's interior loop has an AVX2 build on x86-64 (picked at run time when the CPU has it).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set_source_files_properties(rectification_avx2.cc PROPERTIES
    COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>;-mavx2" COMPILE_DEFINITIONS FATHOM_RECTIFY_AVX2)
endif()
