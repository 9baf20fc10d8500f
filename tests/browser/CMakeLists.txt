# Browser tests of the phone viewer (Playwright driving Debian's chromium against
# fathom-web-standin); screenshots go to build/tests/artifacts/. Exit 77 = chromium absent.
find_program(FATHOM_NODE node)
find_program(FATHOM_CHROMIUM chromium)
if(FATHOM_BUILD_TESTS AND FATHOM_NODE AND TARGET fathom-web-standin)
  add_test(NAME tests/browser/viewer_test
           COMMAND ${FATHOM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/viewer.test.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tests/browser/viewer_test PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 240 RESOURCE_LOCK browser_port_18080
    ENVIRONMENT "FATHOM_STANDIN=$<TARGET_FILE:fathom-web-standin>;FATHOM_UI_DIR=${FATHOM_UI_DIR};FATHOM_ARTIFACTS=${PROJECT_BINARY_DIR}/tests/artifacts;FATHOM_CHROMIUM=${FATHOM_CHROMIUM};FATHOM_BROWSER_PORT=18080")
endif()
