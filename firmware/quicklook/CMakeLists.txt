# The dense quick-look after a survey: SGBM on the saved pairs, fused into a height map and an
# orthophoto over the surveyed surface, written as GeoTIFF through GDAL (libgdal-dev).
if(NOT TARGET GDAL::GDAL)
  message(WARNING "GDAL not found (libgdal-dev): fathom quicklook is not built")
  return()
endif()
fathom_module(NAME fathom_firmware_quicklook
  SOURCES dense_stereo.cc surface_grid.cc geotiff.cc quicklook.cc
  DEPS fathom_firmware_survey fathom_slam_camera opencv_core
  PRIVATE_DEPS opencv_calib3d opencv_imgproc opencv_imgcodecs GDAL::GDAL nlohmann_json::nlohmann_json)
fathom_test(NAME quicklook_test SOURCES quicklook_test.cc
  DEPS fathom_firmware_quicklook fathom_firmware_survey nlohmann_json::nlohmann_json)
