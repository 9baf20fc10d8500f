# fathom (the command-line tool) and fathomd (the daemon).
configure_file(version.h.in ${PROJECT_BINARY_DIR}/generated/firmware/app/version.h @ONLY)

add_executable(fathom fathom_main.cc)
target_link_libraries(fathom PRIVATE fathom_slam_base CLI11::CLI11 spdlog::spdlog)
target_include_directories(fathom PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
fathom_apply_warnings(fathom)

if(FATHOM_BUILD_TESTS)
  add_test(NAME firmware/app/fathom_version COMMAND fathom --version)
  set_tests_properties(firmware/app/fathom_version PROPERTIES
    PASS_REGULAR_EXPRESSION "^fathom ${PROJECT_VERSION}")
endif()
