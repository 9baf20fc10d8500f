# Guidance: GSD, speed and blur, exposure control, the capture policy.
fathom_module(NAME fathom_firmware_guidance
  SOURCES guidance.cc exposure.cc capture_policy.cc
  DEPS fathom_slam_base)
fathom_test(NAME guidance_test SOURCES guidance_test.cc DEPS fathom_firmware_guidance)
fathom_test(NAME exposure_test SOURCES exposure_test.cc DEPS fathom_firmware_guidance)
fathom_test(NAME capture_policy_test SOURCES capture_policy_test.cc DEPS fathom_firmware_guidance)
# Under water (issue 22): the rendered seabed with a fish filling a quarter of the view.
fathom_test(NAME water_guidance_test SOURCES water_guidance_test.cc
  DEPS fathom_firmware_guidance fathom_drivers_virtual_render)
