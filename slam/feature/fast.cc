#include "slam/feature/fast.h"

#include <opencv2/core/hal/intrin.hpp>

#include <algorithm>
#include <bit>
#include <cstddef>

namespace fathom::fast {

namespace baseline {
#include "slam/feature/fast_kernel.inc"
}  // namespace baseline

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
