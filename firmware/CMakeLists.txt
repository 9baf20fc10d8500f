# The daemon and the command-line tool.
add_subdirectory(guidance)
add_subdirectory(survey)
add_subdirectory(quicklook)
add_subdirectory(web)
add_subdirectory(daemon)
add_subdirectory(app)
