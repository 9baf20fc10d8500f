# Survey integration tests: crash safety under kill -9, and the exports read by real COLMAP.
fathom_test(NAME crash_safety_test SOURCES crash_safety_test.cc
  DEPS fathom_firmware_survey opencv_imgcodecs nlohmann_json::nlohmann_json TIMEOUT 120)
fathom_test(NAME colmap_export_test SOURCES colmap_export_test.cc
  DEPS fathom_firmware_survey TIMEOUT 120)
# Needs the virtual rig's scenes (drivers/virtual).
if(TARGET fathom_drivers_virtual_render)
  fathom_test(NAME smart_capture_test SOURCES smart_capture_test.cc
    DEPS fathom_firmware_guidance fathom_drivers_virtual_render TIMEOUT 200)
  fathom_test(NAME exposure_loop_test SOURCES exposure_loop_test.cc
    DEPS fathom_firmware_guidance fathom_drivers_virtual_render TIMEOUT 200)
endif()
