# The virtual rig: rendered stereo worlds with exact ground truth (fathom_drivers_virtual_render)
# served as two GigE Vision cameras over loopback (fathom_drivers_virtual_rig).
fathom_module(NAME fathom_drivers_virtual_render
  SOURCES texture.cc camera_path.cc scene.cc rig_model.cc renderer.cc euroc_writer.cc
  DEPS fathom_slam_base fathom_slam_camera opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE_DEPS yaml-cpp)

fathom_test(NAME camera_path_test SOURCES camera_path_test.cc DEPS fathom_drivers_virtual_render)
fathom_test(NAME render_geometry_test SOURCES render_geometry_test.cc
  DEPS fathom_drivers_virtual_render opencv_calib3d)
