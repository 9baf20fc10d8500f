# Browser tests of the phone viewer: Playwright driving Debian's chromium against
# fathom-web-standin (fast, synthetic) and against a live fathomd on the virtual rig;
# screenshots go to build*/tests/artifacts/. Exit 77 = chromium absent.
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
# The same viewer against a live fathomd on the virtual rig (GigE Vision on 127.0.0.1/127.0.0.2,
# hence the gige lock; its own port, 18082).
if(FATHOM_BUILD_TESTS AND FATHOM_NODE AND TARGET fathomd AND TARGET fathom-virtual-rig)
  add_test(NAME tests/browser/fathomd_viewer_test
           COMMAND ${FATHOM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/fathomd.test.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tests/browser/fathomd_viewer_test PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 420 RESOURCE_LOCK "gige;browser_port_18082"
    ENVIRONMENT "FATHOM_BIN=$<TARGET_FILE_DIR:fathomd>;FATHOM_UI_DIR=${FATHOM_UI_DIR};FATHOM_ARTIFACTS=${PROJECT_BINARY_DIR}/tests/artifacts;FATHOM_CHROMIUM=${FATHOM_CHROMIUM};FATHOM_BROWSER_LIVE_PORT=18082")
endif()
# Figures for the issue note (latency, link use, pairs/s with phones vs none); by hand only:
# cmake --build build --target fathom_measure_web
if(FATHOM_NODE AND TARGET fathomd AND TARGET fathom-virtual-rig)
  add_custom_target(fathom_measure_web
    COMMAND ${CMAKE_COMMAND} -E env FATHOM_ARTIFACTS=${PROJECT_BINARY_DIR}/tests/artifacts
            FATHOM_CHROMIUM=${FATHOM_CHROMIUM}
            ${FATHOM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/measure_fathomd.mjs
            --bin $<TARGET_FILE_DIR:fathomd> --ui ${FATHOM_UI_DIR}
    DEPENDS fathomd fathom fathom-virtual-rig fathom_ui_web
    USES_TERMINAL VERBATIM)
endif()
# The survey report (fathom report) rendered offline and served by fathomd, in Chromium, on the
# tunnel fixture tests/slam renders (its own port, 18084).
if(FATHOM_BUILD_TESTS AND FATHOM_NODE AND TARGET fathomd AND TARGET fathom)
  add_test(NAME tests/browser/report_test
           COMMAND ${FATHOM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/report.test.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tests/browser/report_test PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 400 RESOURCE_LOCK browser_port_18084 FIXTURES_REQUIRED slam_tunnel
    ENVIRONMENT "FATHOM_BIN=$<TARGET_FILE_DIR:fathomd>;FATHOM_UI_DIR=${FATHOM_UI_DIR};FATHOM_ARTIFACTS=${PROJECT_BINARY_DIR}/tests/artifacts;FATHOM_CHROMIUM=${FATHOM_CHROMIUM};FATHOM_REPORT_DATASET=${PROJECT_BINARY_DIR}/fixtures/slam_tunnel_752x480;FATHOM_REPORT_PORT=18084")
endif()
