# Third-party packages, all from Debian 12 (see toolchain/packages-apt.txt).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)  # tests/frontend reads .npz fixtures
if(FATHOM_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
if(FATHOM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()
if(FATHOM_FRONT_END_ONLY)
  return()  # the rest is for the other modules (CMakeLists.txt: FATHOM_FRONT_END_ONLY)
endif()
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
# Boost.Beast/Asio (header-only in 1.74) for the web server.
find_package(Boost 1.74 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS IMPORTED_TARGET aravis-0.8)
pkg_check_modules(GPIOD IMPORTED_TARGET libgpiod)
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
pkg_check_modules(SQLITE3 IMPORTED_TARGET sqlite3)
pkg_check_modules(SYSTEMD IMPORTED_TARGET libsystemd)
# Whole-buffer inflate for the replay's PNG decoder (drivers/camera/replay/png_decoder.h).
pkg_check_modules(LIBDEFLATE REQUIRED IMPORTED_TARGET libdeflate)
# SHA-256 for the survey downloads' checksum list.
pkg_check_modules(NETTLE REQUIRED IMPORTED_TARGET nettle)
# GeoTIFF output of fathom quicklook (firmware/quicklook; libgdal-dev, GDAL 3.6's CMake config).
find_package(GDAL CONFIG QUIET)
find_package(Ceres QUIET)
