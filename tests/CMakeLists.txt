# Integration, end-to-end, browser and benchmark suites (unit tests live beside the code).
add_subdirectory(browser)
add_subdirectory(eval)
add_subdirectory(capture)
add_subdirectory(survey)
add_subdirectory(frontend)
add_subdirectory(arm)
add_subdirectory(slam)
add_subdirectory(e2e)
