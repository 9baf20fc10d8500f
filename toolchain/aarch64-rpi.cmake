# Cross-build for Raspberry Pi OS bookworm (aarch64). Placeholder: set FATHOM_RPI_SYSROOT to a
# sysroot holding the -dev packages of toolchain/packages-apt.txt (see docs/development.md).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
if(DEFINED ENV{FATHOM_RPI_SYSROOT})
  set(CMAKE_SYSROOT $ENV{FATHOM_RPI_SYSROOT})
endif()
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_CXX_FLAGS_INIT "-mcpu=cortex-a72")
