// The grey remap's interior loop for AVX2 (16 pixels a step). CMake compiles this file with
// -mavx2 on x86-64 and defines FATHOM_RECTIFY_AVX2.
#include "slam/camera/remap_kernel.h"

#if defined(FATHOM_RECTIFY_AVX2)
#define CV_CPU_DISPATCH_MODE AVX2
#include "slam/feature/opencv_avx2.inc"
static_assert(cv::v_uint16::nlanes == 16, "AVX2: 16 pixels a step");

#include <cstring>

namespace fathom::remap::avx2 {
namespace kernel {
#include "slam/camera/remap_kernel.inc"
}  // namespace kernel

bool Available() { return __builtin_cpu_supports("avx2"); }

int RemapInteriorRun(const uint8_t* pairs, int pair_stride, const int16_t* m, const uint16_t* f,
                     int u, int end, uint8_t* d) {
  return kernel::RemapInteriorRun(pairs, pair_stride, m, f, u, end, d);
}
}  // namespace fathom::remap::avx2
#else
namespace fathom::remap::avx2 {
bool Available() { return false; }
int RemapInteriorRun(const uint8_t*, int, const int16_t*, const uint16_t*, int u, int, uint8_t*) {
  return u;
}
}  // namespace fathom::remap::avx2
#endif
