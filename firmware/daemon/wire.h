// The guidance classes and LED indications as the phone protocol and the GPIO panel name them.
#pragma once

#include "drivers/gpio/gpio_panel.h"
#include "firmware/daemon/survey_state.h"
#include "firmware/guidance/guidance.h"
#include "firmware/web/protocol.h"

namespace fathom {

inline web::GsdClass ToWire(GsdClass c) {
  switch (c) {
    case GsdClass::kTooClose:
      return web::GsdClass::kTooClose;
    case GsdClass::kInRange:
      return web::GsdClass::kInRange;
    case GsdClass::kTooFar:
      return web::GsdClass::kTooFar;
    case GsdClass::kUnknown:
      break;
  }
  return web::GsdClass::kUnknown;
}

inline web::SpeedClass ToWire(SpeedClass c) {
  switch (c) {
    case SpeedClass::kOk:
      return web::SpeedClass::kOk;
    case SpeedClass::kTooFast:
      return web::SpeedClass::kTooFast;
    case SpeedClass::kUnknown:
      break;
  }
  return web::SpeedClass::kUnknown;
}

inline LedPattern PatternFor(LedIndication indication) {
  switch (indication) {
    case LedIndication::kIdle:
      return LedPattern::kSlowBlink;
    case LedIndication::kSurveying:
      return LedPattern::kDoubleFlash;
    case LedIndication::kPaused:
      return LedPattern::kSolid;
    case LedIndication::kLost:
      return LedPattern::kTripleFlash;
    case LedIndication::kFault:
      return LedPattern::kSos;
    case LedIndication::kTooClose:
      return LedPattern::kQuadFlash;
    case LedIndication::kTooFar:
      return LedPattern::kLongFlash;
    case LedIndication::kTooFast:
      return LedPattern::kFastBlink;
    case LedIndication::kStorageLow:
      return LedPattern::kLongShort;
  }
  return LedPattern::kSlowBlink;
}

}  // namespace fathom
