# Cross-build for Raspberry Pi OS bookworm (aarch64, Cortex-A72 = Pi 4; its code runs on the Pi
# 5's A76 too) with Debian's aarch64-linux-gnu-g++. The libraries come from a sysroot:
# FATHOM_RPI_SYSROOT (cache variable or environment) names a folder holding the -dev packages
# (a Pi's root file system, or toolchain/arm64-sysroot.sh's unpacked Debian arm64 packages, as
# `make test-arm` uses); without one, the compiler's own /usr/aarch64-linux-gnu and any
# multiarch arm64 packages are used. Tests run under qemu-aarch64 when it is installed
# (CMAKE_CROSSCOMPILING_EMULATOR: ctest runs them as on the Pi). See docs/development.md.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

if(NOT FATHOM_RPI_SYSROOT AND DEFINED ENV{FATHOM_RPI_SYSROOT})
  set(FATHOM_RPI_SYSROOT $ENV{FATHOM_RPI_SYSROOT})
endif()
# try_compile projects see this file again: hand them the sysroot.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES FATHOM_RPI_SYSROOT)
if(FATHOM_RPI_SYSROOT)
  set(FATHOM_RPI_SYSROOT ${FATHOM_RPI_SYSROOT} CACHE PATH "aarch64 sysroot")
  set(CMAKE_SYSROOT ${FATHOM_RPI_SYSROOT})
  set(fathom_qemu_prefix ${FATHOM_RPI_SYSROOT})
  # pkg-config: the sysroot's .pc files, their paths prefixed with the sysroot.
  set(ENV{PKG_CONFIG_SYSROOT_DIR} ${FATHOM_RPI_SYSROOT})
  set(ENV{PKG_CONFIG_LIBDIR}
      "${FATHOM_RPI_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${FATHOM_RPI_SYSROOT}/usr/share/pkgconfig")
else()
  set(fathom_qemu_prefix /usr/aarch64-linux-gnu)
endif()
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# NEON is always there on AArch64; -mcpu also tunes for the A72's pipeline.
set(CMAKE_C_FLAGS_INIT "-mcpu=cortex-a72")
set(CMAKE_CXX_FLAGS_INIT "-mcpu=cortex-a72")

find_program(FATHOM_QEMU_AARCH64 qemu-aarch64)
if(FATHOM_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${FATHOM_QEMU_AARCH64} -L ${fathom_qemu_prefix})
endif()
