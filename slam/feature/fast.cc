#include "slam/feature/fast.h"

#include <opencv2/core/hal/intrin.hpp>

#include <algorithm>
#include <bit>
#include <cstddef>

namespace fathom::fast {

namespace baseline {
#include "slam/feature/fast_kernel.inc"
}  // namespace baseline

int Score(const Image& image, int x, int y) {
  const uint8_t* p = image.data + static_cast<ptrdiff_t>(y) * image.stride + x;
  int q[16];
  for (int k = 0; k < 16; ++k)
    q[k] = p[baseline::kCircle[k][1] * image.stride + baseline::kCircle[k][0]];
  const int c = p[0];
  int best = 0;
  for (int k = 0; k < 16; ++k) {
    int lo = 255, hi = 0;
    for (int j = 0; j < 9; ++j) {
      lo = std::min(lo, q[(k + j) & 15]);
      hi = std::max(hi, q[(k + j) & 15]);
    }
    best = std::max({best, lo - c, c - hi});
  }
  return best;
}

int Detect(const Image& image, const Roi& roi, int threshold, uint16_t* score_rows,
           int16_t* candidates, int row_cap, Corner* corners, int capacity) {
  static const bool use_avx2 = avx2::Available();
  if (use_avx2) {
    return avx2::Detect(image, roi, threshold, score_rows, candidates, row_cap, corners, capacity);
  }
  return baseline::Detect(image, roi, threshold, score_rows, candidates, row_cap, corners,
                          capacity);
}

}  // namespace fathom::fast
