// StereoFrame: one triggered pair of images with its timing and exposure settings.
#pragma once

#include "slam/base/image.h"

#include <cstdint>

namespace fathom {

// What every capture backend hands to the pipeline for one trigger. Times are in nanoseconds
// on the host's monotonic clock unless a field says otherwise; exposure-start times come from
// the cameras' own timestamps mapped to that clock where the backend can, else 0.
struct StereoFrame {
  uint64_t sequence = 0;                  // trigger sequence number, strictly increasing per source
  int64_t trigger_time_ns = 0;            // when the trigger was issued (dataset time for replays)
  int64_t exposure_start_ns[2] = {0, 0};  // left, right
  double exposure_us = 0.0;               // exposure time both cameras used for this pair
  double gain_db = 0.0;                   // analogue gain both cameras used for this pair
  Image left;
  Image right;

  PixelFormat format() const { return left.format(); }
  bool empty() const { return left.empty() || right.empty(); }
};

}  // namespace fathom
