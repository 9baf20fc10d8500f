fathom_module(NAME fathom_slam_camera
  SOURCES camera_model.cc rig.cc rig_io.cc rectification.cc calibration.cc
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
