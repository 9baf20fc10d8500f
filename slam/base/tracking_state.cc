#include "slam/base/tracking_state.h"

#include <cstring>
#include <initializer_list>

namespace fathom {

const char* TrackingStateName(TrackingState state) {
  switch (state) {
    case TrackingState::kNotInitialized:
      return "not_initialized";
    case TrackingState::kTracking:
      return "tracking";
    case TrackingState::kRelocalized:
      return "relocalized";
    case TrackingState::kLost:
      return "lost";
  }
  return "unknown";
}

bool ParseTrackingState(const char* name, TrackingState* state) {
  for (TrackingState s : {TrackingState::kNotInitialized, TrackingState::kTracking,
                          TrackingState::kRelocalized, TrackingState::kLost}) {
    if (std::strcmp(name, TrackingStateName(s)) == 0) {
      *state = s;
      return true;
    }
  }
  return false;
}

}  // namespace fathom
