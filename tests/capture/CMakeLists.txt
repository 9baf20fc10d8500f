# Capture integration tests and the capture benchmark: the Aravis backend over loopback GigE.
if(NOT TARGET fathom_drivers_aravis)
  return()
endif()
fathom_test(NAME aravis_capture_test SOURCES aravis_capture_test.cc
  DEPS fathom_drivers_aravis fathom_drivers_aravis_fake TIMEOUT 240)
if(TARGET tests_capture_aravis_capture_test)
  set_tests_properties(tests/capture/aravis_capture_test PROPERTIES RESOURCE_LOCK gige)
endif()
