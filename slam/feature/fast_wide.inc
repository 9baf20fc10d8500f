// What fast_avx2.cc and fast_avx512.cc share: OpenCV's universal intrinsics for the instruction
// set the including file names (FATHOM_FAST_ISA, the namespace; FATHOM_FAST_LANES, bytes per
// vector; CV_CPU_DISPATCH_MODE and the CV_* macros beyond AVX2), the FAST kernel compiled in
// fathom::fast::FATHOM_FAST_ISA, and its Detect (likewise the 6/5 resampler, and for AVX2 the
// BRIEF patch smoothing). Include once, only from those two files, which
// CMake builds with the instruction set's -m flags.
//
#include "slam/feature/opencv_avx2.inc"

#include <opencv2/core/mat.hpp>
static_assert(cv::v_uint8::nlanes == FATHOM_FAST_LANES,
              "the kernel's width must be the instruction set's (OpenCV's wide intrinsics)");

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstring>

namespace fathom::fast::FATHOM_FAST_ISA {

namespace kernel {
#include "slam/feature/fast_kernel.inc"
}  // namespace kernel

int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity) {
  return kernel::Detect(image, roi, threshold, scratch, corners, capacity);
}

namespace resampler {
#include "slam/feature/six_fifths_kernel.inc"
}  // namespace resampler

void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst) {
  resampler::DownscaleSixFifths(src, row, dst);
}

#if FATHOM_FAST_LANES == 32  // one patch row a vector
namespace smoother {
#include "slam/feature/smooth_kernel.inc"
}  // namespace smoother

void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out) {
  smoother::SmoothPatchBinomial7(center, stride, out);
}
#endif

}  // namespace fathom::fast::FATHOM_FAST_ISA
