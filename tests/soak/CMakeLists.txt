# fathom-soak: hours of fathomd on the virtual rig (make soak HOURS=N; never in make test).
if(FATHOM_BUILD_TESTS)
  add_executable(fathom-soak soak_main.cc)
  set_target_properties(fathom-soak PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
  target_include_directories(fathom-soak PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fathom-soak PRIVATE nlohmann_json::nlohmann_json Boost::headers
                        Threads::Threads GTest::gtest)
  target_compile_definitions(fathom-soak PRIVATE FATHOM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  fathom_apply_warnings(fathom-soak)
endif()
