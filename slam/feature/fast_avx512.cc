// The FAST kernel for AVX-512 (64 pixels a vector; F, CD, BW, DQ, VL, OpenCV's AVX512_SKX
// level). CMake compiles this file with those -m flags on x86-64 and defines
// FATHOM_FAST_AVX512.
#include "slam/feature/fast.h"

#if defined(FATHOM_FAST_AVX512)
#define CV_CPU_DISPATCH_MODE AVX512_SKX
#define CV_FP16 1
#define CV_FMA3 1
#define CV_AVX_512F 1
#define CV_AVX512_COMMON 1
#define CV_AVX_512CD 1
#define CV_AVX512_SKX 1
#define CV_AVX_512VL 1
#define CV_AVX_512BW 1
#define CV_AVX_512DQ 1
#define FATHOM_FAST_ISA avx512
#define FATHOM_FAST_LANES 64
#include "slam/feature/fast_wide.inc"

namespace fathom::fast::avx512 {
bool Available() {
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512cd") &&
         __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq") &&
         __builtin_cpu_supports("avx512vl");
}
}  // namespace fathom::fast::avx512
#else
namespace fathom::fast::avx512 {
bool Available() { return false; }
int Detect(const Image&, const Roi&, int, uint8_t*, Corner*, int) { return 0; }
void DownscaleSixFifths(const cv::Mat&, uint8_t*, cv::Mat*) {}
}  // namespace fathom::fast::avx512
#endif
