// The FAST kernel for AVX2 (32 pixels a vector). CMake compiles this file with -mavx2 on x86-64
// and defines FATHOM_FAST_AVX2.
#include "slam/feature/fast.h"

#if defined(FATHOM_FAST_AVX2)
#define CV_CPU_DISPATCH_MODE AVX2
#define FATHOM_FAST_ISA avx2
#define FATHOM_FAST_LANES 32
#include "slam/feature/fast_wide.inc"

namespace fathom::fast::avx2 {
bool Available() { return __builtin_cpu_supports("avx2"); }
}  // namespace fathom::fast::avx2
#else
namespace fathom::fast::avx2 {
bool Available() { return false; }
int Detect(const Image&, const Roi&, int, uint8_t*, Corner*, int) { return 0; }
void DownscaleSixFifths(const cv::Mat&, uint8_t*, cv::Mat*) {}
void SmoothPatchBinomial7(const uint8_t*, int, uint8_t*) {}
}  // namespace fathom::fast::avx2
#endif
