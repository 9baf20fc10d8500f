# GPIO: debounced buttons and the status LED, through libgpiod 1.6 when the build has it.
if(TARGET PkgConfig::GPIOD)
  set(fathom_gpiod_source gpiod_lines.cc)
  set(fathom_gpiod_lib PkgConfig::GPIOD)
else()
  set(fathom_gpiod_source gpiod_lines_none.cc)
  set(fathom_gpiod_lib "")
endif()
fathom_module(NAME fathom_drivers_gpio
  SOURCES button_debouncer.cc led_pattern.cc gpio_lines.cc file_gpio_lines.cc gpio_panel.cc ${fathom_gpiod_source}
  DEPS Threads::Threads
  PRIVATE_DEPS ${fathom_gpiod_lib})

fathom_test(NAME button_debouncer_test SOURCES button_debouncer_test.cc DEPS fathom_drivers_gpio)
fathom_test(NAME led_pattern_test SOURCES led_pattern_test.cc DEPS fathom_drivers_gpio)
fathom_test(NAME gpio_panel_test SOURCES gpio_panel_test.cc DEPS fathom_drivers_gpio)
fathom_test(NAME file_gpio_lines_test SOURCES file_gpio_lines_test.cc DEPS fathom_drivers_gpio)
if(TARGET PkgConfig::GPIOD AND FATHOM_BUILD_TESTS)
  # Its own main: exits 77 when the machine has no gpiochip.
  add_executable(drivers_gpio_gpiod_device_test gpiod_device_test.cc)
  set_target_properties(drivers_gpio_gpiod_device_test PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(drivers_gpio_gpiod_device_test PRIVATE fathom_drivers_gpio GTest::gtest)
  fathom_apply_warnings(drivers_gpio_gpiod_device_test)
  add_test(NAME drivers/gpio/gpiod_device_test COMMAND drivers_gpio_gpiod_device_test)
  set_tests_properties(drivers/gpio/gpiod_device_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60
    LABELS device)
endif()
