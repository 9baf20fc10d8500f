// SurveyStateMachine: idle → surveying ↔ paused → stopped, driven by the phone and GPIO buttons.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace fathom {

// What the survey is doing. Tracking runs in every state; only kSurveying saves pairs.
enum class SurveyState : uint8_t {
  kIdle,       // tracking and guiding, no survey folder open
  kSurveying,  // a survey folder is open and the capture policy saves pairs
  kPaused,     // the folder stays open, nothing is saved
  kStopped,    // the last survey was closed; a new start opens a new folder
};

enum class SurveyCommand : uint8_t { kStart, kStop, kPause, kResume, kTogglePause, kMark };

std::string_view SurveyStateName(SurveyState state);        // "idle", "surveying", ...
std::string_view SurveyCommandName(SurveyCommand command);  // "start", "stop", ...
bool ParseSurveyCommand(std::string_view name, SurveyCommand* command);

// The outcome of one command: whether it was accepted, and what the daemon must do about the
// survey folder. A refused command carries one sentence saying why (shown on the phone).
struct SurveyTransition {
  bool accepted = false;
  SurveyState from = SurveyState::kIdle;
  SurveyState to = SurveyState::kIdle;
  bool open_survey = false;   // create a new survey folder before saving
  bool close_survey = false;  // finish and close the open folder
  bool mark = false;          // record a mark at the current pose
  std::string reason;         // why a command was refused
};

// Pure state logic; the daemon owns one and calls it from its control thread only.
class SurveyStateMachine {
 public:
  SurveyTransition Apply(SurveyCommand command);
  // Undoes an accepted transition whose action failed (the survey folder could not be
  // opened): the state is `t.from` again.
  void Revert(const SurveyTransition& t) {
    if (t.accepted) state_ = t.from;
  }
  SurveyState state() const { return state_; }
  bool saving() const { return state_ == SurveyState::kSurveying; }
  bool survey_open() const {
    return state_ == SurveyState::kSurveying || state_ == SurveyState::kPaused;
  }

 private:
  SurveyState state_ = SurveyState::kIdle;
};

// The housing's buttons (reed switches). Under water they are the only controls, so a stop
// needs a long press: a diver brushing the start/stop switch must not end a dive's survey.
enum class SurveyButton : uint8_t { kStartStop, kPause, kMark };
enum class ButtonGesture : uint8_t { kPress, kLongPress };

// The command a button gesture means in `state`; false when the gesture means nothing there.
bool CommandForButton(SurveyState state, SurveyButton button, ButtonGesture gesture,
                      SurveyCommand* command);

// What the status LED shows: one indication per situation, in priority order (a fault beats
// a lost track beats guidance beats the survey state). The patterns are firmware/daemon/wire.h's
// PatternFor (docs/hardware.md "Buttons and LED").
enum class LedIndication : uint8_t {
  kIdle,        // slow blink: tracking, not surveying
  kSurveying,   // double flash: saving, in range
  kPaused,      // solid
  kLost,        // triple flash: tracking lost / relocalising
  kFault,       // SOS: a camera fault, under-voltage, or the survey stopped saving
  kTooClose,    // quad flash: surveying nearer than the target GSD
  kTooFar,      // long flash: surveying further than the target GSD
  kTooFast,     // fast blink: surveying faster than the blur tolerance allows
  kStorageLow,  // long-short: surveying, the storage lasts less than gpio.storage_low_min
};
LedIndication IndicationFor(SurveyState state, bool tracking_ok, bool fault);

// What guidance says of the current view, for the LED while surveying.
struct LedGuidance {
  bool too_close = false;
  bool too_far = false;
  bool too_fast = false;
  bool storage_low = false;
};
// As above; while surveying and tracking, too fast beats too close beats too far beats storage
// low beats plain surveying (the momentary, actionable cue first).
LedIndication IndicationFor(SurveyState state, bool tracking_ok, bool fault,
                            const LedGuidance& guidance);

}  // namespace fathom
