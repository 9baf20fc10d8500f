// TrackingState: whether the estimator trusts the pose of a frame; shared by SLAM and guidance.
#pragma once

#include <cstdint>

namespace fathom {

enum class TrackingState : uint8_t {
  kNotInitialized,  // no map yet (waiting for a pair with enough stereo matches)
  kTracking,        // pose trusted
  kRelocalized,     // pose trusted again after being lost (this frame)
  kLost,            // no trusted pose for this frame
};

// "not_initialized", "tracking", "relocalized", "lost" (the names in trajectory.csv).
const char* TrackingStateName(TrackingState state);
// Parses a name TrackingStateName gives; false for anything else.
bool ParseTrackingState(const char* name, TrackingState* state);
// Whether a frame in `state` has a pose to use.
inline bool IsTrusted(TrackingState state) {
  return state == TrackingState::kTracking || state == TrackingState::kRelocalized;
}

}  // namespace fathom
