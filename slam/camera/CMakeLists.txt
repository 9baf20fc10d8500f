fathom_module(NAME fathom_slam_camera
  SOURCES camera_model.cc rig.cc
  DEPS fathom_slam_base)
fathom_test(NAME camera_model_test SOURCES camera_model_test.cc DEPS fathom_slam_camera)
