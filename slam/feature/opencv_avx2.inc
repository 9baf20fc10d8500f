// OpenCV's universal intrinsics for a file CMake builds with -mavx2 (or wider) that has defined
// CV_CPU_DISPATCH_MODE (and the CV_* macros beyond AVX2): fast_wide.inc, and
// slam/camera/rectification_avx2.cc. Include before any other OpenCV header.
//
// Outside OpenCV's own build its headers only turn SSE2 on; say what the -m flags provide (both
// sets include everything up to AVX2). OpenCV's intrinsics then live in their own namespace
// (hal_<mode>), so no wide code can leak into other builds through shared inline functions.
#include <immintrin.h>
#define CV_SSE3 1
#define CV_SSSE3 1
#define CV_SSE4_1 1
#define CV_SSE4_2 1
#define CV_POPCNT 1
#define CV_AVX 1
#define CV_AVX2 1
#include <opencv2/core/hal/intrin.hpp>
