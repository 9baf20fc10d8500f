// The FAST kernel for AVX2 (32 pixels a vector). CMake compiles this file with -mavx2 on x86-64
// and defines FATHOM_FAST_AVX2; OpenCV's intrinsics then live in their own namespace
// (hal_AVX2), so no AVX2 code can leak into the baseline build through shared inline functions.
#include "slam/feature/fast.h"

#if defined(FATHOM_FAST_AVX2)
// Outside OpenCV's own build its headers only turn SSE2 on; say what -mavx2 provides.
#include <immintrin.h>
#define CV_CPU_DISPATCH_MODE AVX2
#define CV_SSE3 1
#define CV_SSSE3 1
#define CV_SSE4_1 1
#define CV_SSE4_2 1
#define CV_POPCNT 1
#define CV_AVX 1
#define CV_AVX2 1
#include <opencv2/core/hal/intrin.hpp>
static_assert(cv::v_uint8::nlanes == 32, "the AVX2 kernel needs OpenCV's 256-bit intrinsics");

#include <algorithm>
#include <bit>
#include <cstddef>
#endif

namespace fathom::fast::avx2 {

#if defined(FATHOM_FAST_AVX2)
namespace kernel {
#include "slam/feature/fast_kernel.inc"
}  // namespace kernel

bool Available() { return __builtin_cpu_supports("avx2"); }

int Detect(const Image& image, const Roi& roi, int threshold, uint16_t* score_rows,
           int16_t* candidates, int row_cap, Corner* corners, int capacity) {
  return kernel::Detect(image, roi, threshold, score_rows, candidates, row_cap, corners, capacity);
}
#else
bool Available() { return false; }

int Detect(const Image&, const Roi&, int, uint16_t*, int16_t*, int, Corner*, int) { return 0; }
#endif

}  // namespace fathom::fast::avx2
