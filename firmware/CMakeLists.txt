# The daemon and the command-line tool.
add_subdirectory(web)
add_subdirectory(app)
