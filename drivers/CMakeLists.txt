# Cameras and GPIO behind small interfaces; each backend in its own folder.
add_subdirectory(camera/pairing)
add_subdirectory(camera)
add_subdirectory(gpio)
add_subdirectory(virtual)
