# Cameras and GPIO behind small interfaces; each backend in its own folder.
