# The daemon's own logic: survey state machine, system monitor (pipeline wiring follows).
fathom_module(NAME fathom_firmware_daemon
  SOURCES survey_state.cc system_monitor.cc)
fathom_test(NAME survey_state_test SOURCES survey_state_test.cc DEPS fathom_firmware_daemon)
fathom_test(NAME system_monitor_test SOURCES system_monitor_test.cc DEPS fathom_firmware_daemon)
