# Capture integration tests and the capture benchmark: the Aravis backend over loopback GigE.
if(NOT TARGET fathom_drivers_aravis)
  return()
endif()
fathom_test(NAME aravis_capture_test SOURCES aravis_capture_test.cc
  DEPS fathom_drivers_aravis fathom_drivers_aravis_fake TIMEOUT 240)
if(TARGET tests_capture_aravis_capture_test)
  set_tests_properties(tests/capture/aravis_capture_test PROPERTIES RESOURCE_LOCK gige)
endif()

# make bench: pair rate, trigger skew and capture-thread CPU at 1280x1024 BayerRG8.
fathom_benchmark(NAME capture_bench SOURCES capture_bench.cc
  DEPS fathom_drivers_aravis fathom_drivers_aravis_fake)

# The built `fathom capture` against the fakes (needs the fathom executable).
if(TARGET fathom)
  fathom_test(NAME capture_command_test SOURCES capture_command_test.cc
    DEPS fathom_drivers_aravis_fake TIMEOUT 120)
  if(TARGET tests_capture_capture_command_test)
    target_compile_definitions(tests_capture_capture_command_test PRIVATE
      FATHOM_BIN="$<TARGET_FILE:fathom>")
    add_dependencies(tests_capture_capture_command_test fathom)
    set_tests_properties(tests/capture/capture_command_test PROPERTIES RESOURCE_LOCK gige)
  endif()
endif()
