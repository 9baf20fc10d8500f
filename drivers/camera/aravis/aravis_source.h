// The Aravis StereoSource: two GigE Vision or USB3 Vision cameras, software-triggered together.
#pragma once

#include "drivers/camera/stereo_source.h"

#include <memory>

namespace fathom {

// Tuning that fathom.yaml does not expose; defaults suit real rigs and the loopback fakes.
struct AravisTuning {
  // Triggers issued before the oldest one's pair is complete. 1 = strictly one at a time;
  // 2 lets the next exposure overlap the previous transfer. Pairing stays by sequence.
  int max_in_flight = 2;
  // A trigger call (GVCP) still running after this long means the camera is gone; the loss is
  // reported at once even though Aravis' own retries take longer to give up.
  int trigger_stall_ms = 400;
  // Reopen back-off after a loss: first wait, doubled up to the maximum.
  int reopen_first_ms = 100;
  int reopen_max_ms = 2000;
  // How long Aravis waits for the missing packets of a frame (after requesting resends)
  // before handing it over as incomplete.
  int frame_retention_ms = 100;
};

// A new Aravis source with explicit tuning (NewAravisStereoSource() uses the defaults).
std::unique_ptr<StereoSource> NewAravisStereoSource(const AravisTuning& tuning);

}  // namespace fathom
