# The daemon and the command-line tool.
add_subdirectory(app)
