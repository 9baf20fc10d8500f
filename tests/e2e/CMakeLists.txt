# fathomd end to end on the virtual rig (real Aravis over loopback, real WebSocket client).
fathom_test(NAME fathomd_e2e_test SOURCES fathomd_e2e_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads TIMEOUT 240)
if(TARGET tests_e2e_fathomd_e2e_test)
  add_dependencies(tests_e2e_fathomd_e2e_test fathomd fathom fathom-virtual-rig)
  set_tests_properties(tests/e2e/fathomd_e2e_test PROPERTIES RESOURCE_LOCK gige)
endif()
# fathomd daemon behaviour on the virtual rig: a stalled viewer, map save/load.
fathom_test(NAME fathomd_daemon_test SOURCES fathomd_daemon_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads TIMEOUT 300)
if(TARGET tests_e2e_fathomd_daemon_test)
  add_dependencies(tests_e2e_fathomd_daemon_test fathomd fathom fathom-virtual-rig)
  set_tests_properties(tests/e2e/fathomd_daemon_test PROPERTIES RESOURCE_LOCK gige)
endif()
# The systemd watchdog: a hung tracking thread stops the pings (its own notify socket).
fathom_test(NAME fathomd_watchdog_test SOURCES fathomd_watchdog_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads TIMEOUT 180)
if(TARGET tests_e2e_fathomd_watchdog_test)
  add_dependencies(tests_e2e_fathomd_watchdog_test fathomd fathom-virtual-rig)
  set_tests_properties(tests/e2e/fathomd_watchdog_test PROPERTIES RESOURCE_LOCK gige)
endif()
# Under water the buttons are the whole interface: fathomd's GPIO panel on fake lines (files),
# no phone: start, mark, pause, stop by button and the LED's patterns (issue 22).
fathom_test(NAME fathomd_gpio_test SOURCES fathomd_gpio_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads TIMEOUT 600)
if(TARGET tests_e2e_fathomd_gpio_test)
  add_dependencies(tests_e2e_fathomd_gpio_test fathomd fathom fathom-virtual-rig)
  set_tests_properties(tests/e2e/fathomd_gpio_test PROPERTIES RESOURCE_LOCK gige)
endif()
# fathomd under field faults on the virtual rig (disk full, ...): what the phone sees.
fathom_test(NAME fathomd_faults_test SOURCES fathomd_faults_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads TIMEOUT 300)
if(TARGET tests_e2e_fathomd_faults_test)
  add_dependencies(tests_e2e_fathomd_faults_test fathomd fathom fathom-virtual-rig)
  set_tests_properties(tests/e2e/fathomd_faults_test PROPERTIES RESOURCE_LOCK gige)
endif()
# The fault suites too long for make test (make test-faults: ctest -L faults): cameras unplugged,
# a slow card, signals during map save/load, power loss. fault_shim.c is their LD_PRELOAD shim.
if(FATHOM_BUILD_TESTS)
  add_library(fathom_fault_shim SHARED fault_shim.c)
  target_link_libraries(fathom_fault_shim PRIVATE ${CMAKE_DL_LIBS})
  set_target_properties(fathom_fault_shim PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
  # The shim is preloaded into fathomd: no sanitizer runtime of its own (ASan must come first).
  target_compile_options(fathom_fault_shim PRIVATE -fno-sanitize=all)
  target_link_options(fathom_fault_shim PRIVATE -fno-sanitize=all)
endif()
fathom_test(NAME fathomd_faults_long_test SOURCES fathomd_faults_long_test.cc
  DEPS nlohmann_json::nlohmann_json Boost::headers Threads::Threads LABELS faults TIMEOUT 900)
if(TARGET tests_e2e_fathomd_faults_long_test)
  add_dependencies(tests_e2e_fathomd_faults_long_test fathomd fathom fathom-virtual-rig
                   fathom_fault_shim)
  target_compile_definitions(tests_e2e_fathomd_faults_long_test PRIVATE
    FATHOM_FAULT_SHIM="$<TARGET_FILE:fathom_fault_shim>")
  set_tests_properties(tests/e2e/fathomd_faults_long_test PROPERTIES RESOURCE_LOCK gige)
endif()
