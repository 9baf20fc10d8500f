# The ATE tool: trajectory alignment and error figures for tests, benchmarks and fathom-ate.
fathom_module(NAME fathom_tests_eval
  SOURCES trajectory_eval.cc
  DEPS fathom_slam_base Eigen3::Eigen)
add_executable(fathom-ate ate_main.cc)
target_link_libraries(fathom-ate PRIVATE fathom_tests_eval CLI11::CLI11)
fathom_apply_warnings(fathom-ate)
fathom_test(NAME trajectory_eval_test SOURCES trajectory_eval_test.cc DEPS fathom_tests_eval)
# fathom-stereo-bias: stereo and map depth against a rendered scene's true depth (diagnostic,
# by hand; tests/slam/README.md "Scale error").
if(TARGET fathom_firmware_daemon AND TARGET fathom_drivers_virtual_render)
  add_executable(fathom-stereo-bias stereo_bias_main.cc)
  target_link_libraries(fathom-stereo-bias PRIVATE fathom_tests_eval fathom_firmware_daemon
    fathom_drivers_virtual_render CLI11::CLI11 opencv_imgcodecs)
  fathom_apply_warnings(fathom-stereo-bias)
endif()
