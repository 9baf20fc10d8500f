#include "slam/feature/fast.h"

#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/core/mat.hpp>

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstring>

namespace fathom::fast {

namespace baseline {
#include "slam/feature/fast_kernel.inc"
#include "slam/feature/six_fifths_kernel.inc"
#include "slam/feature/smooth_kernel.inc"
}  // namespace baseline

int Score(const Image& image, int x, int y) {
  const uint8_t* p = image.data + static_cast<ptrdiff_t>(y) * image.stride + x;
  // Extremes of every arc of 9 by doubling: pairs, quads, eights, then the ninth pixel.
  int lo[16], hi[16];
  for (int k = 0; k < 16; ++k) {
    lo[k] = hi[k] = p[baseline::kCircle[k][1] * image.stride + baseline::kCircle[k][0]];
  }
  const int ninth[16] = {lo[8], lo[9], lo[10], lo[11], lo[12], lo[13], lo[14], lo[15],
                         lo[0], lo[1], lo[2],  lo[3],  lo[4],  lo[5],  lo[6],  lo[7]};
  for (int span = 1; span <= 4; span *= 2) {
    int next_lo[16], next_hi[16];
    for (int k = 0; k < 16; ++k) {
      next_lo[k] = std::min(lo[k], lo[(k + span) & 15]);
      next_hi[k] = std::max(hi[k], hi[(k + span) & 15]);
    }
    std::copy(next_lo, next_lo + 16, lo);
    std::copy(next_hi, next_hi + 16, hi);
  }
  const int c = p[0];
  int best = 0;
  for (int k = 0; k < 16; ++k) {  // arc k: pixels k..k + 7, then pixel k + 8
    best = std::max({best, std::min(lo[k], ninth[k]) - c, c - std::max(hi[k], ninth[k])});
  }
  return best;
}

int Detect(const Image& image, const Roi& roi, int threshold, uint8_t* scratch, Corner* corners,
           int capacity) {
  static const bool use_avx512 = avx512::Available();
  static const bool use_avx2 = avx2::Available();
  if (use_avx512) return avx512::Detect(image, roi, threshold, scratch, corners, capacity);
  if (use_avx2) {
    return avx2::Detect(image, roi, threshold, scratch, corners, capacity);
  }
  return baseline::Detect(image, roi, threshold, scratch, corners, capacity);
}

void DownscaleSixFifths(const cv::Mat& src, uint8_t* row, cv::Mat* dst) {
  static const bool use_avx512 = avx512::Available();
  static const bool use_avx2 = avx2::Available();
  if (use_avx512) return avx512::DownscaleSixFifths(src, row, dst);
  if (use_avx2) return avx2::DownscaleSixFifths(src, row, dst);
  baseline::DownscaleSixFifths(src, row, dst);
}

void SmoothPatchBinomial7(const uint8_t* center, int stride, uint8_t* out) {
  // (AVX-512 would hold two patch rows a vector: not built; AVX-512 CPUs run the AVX2 one.)
  static const bool use_avx2 = avx2::Available();
  if (use_avx2) return avx2::SmoothPatchBinomial7(center, stride, out);
  baseline::SmoothPatchBinomial7(center, stride, out);
}

}  // namespace fathom::fast
