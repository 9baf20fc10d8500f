#include "firmware/daemon/survey_state.h"

#include <array>
#include <utility>

namespace fathom {
namespace {

constexpr std::array<std::pair<SurveyCommand, std::string_view>, 6> kCommandNames = {{
    {SurveyCommand::kStart, "start"},
    {SurveyCommand::kStop, "stop"},
    {SurveyCommand::kPause, "pause"},
    {SurveyCommand::kResume, "resume"},
    {SurveyCommand::kTogglePause, "toggle_pause"},
    {SurveyCommand::kMark, "mark"},
}};

}  // namespace

std::string_view SurveyStateName(SurveyState state) {
  switch (state) {
    case SurveyState::kIdle:
      return "idle";
    case SurveyState::kSurveying:
      return "surveying";
    case SurveyState::kPaused:
      return "paused";
    case SurveyState::kStopped:
      return "stopped";
  }
  return "idle";
}

std::string_view SurveyCommandName(SurveyCommand command) {
  for (const auto& [c, name] : kCommandNames) {
    if (c == command) return name;
  }
  return "start";
}

bool ParseSurveyCommand(std::string_view name, SurveyCommand* command) {
  for (const auto& [c, n] : kCommandNames) {
    if (n == name) {
      *command = c;
      return true;
    }
  }
  return false;
}

SurveyTransition SurveyStateMachine::Apply(SurveyCommand command) {
  SurveyTransition t;
  t.from = state_;
  t.to = state_;
  auto refuse = [&](std::string reason) {
    t.reason = std::move(reason);
    return t;
  };
  if (command == SurveyCommand::kTogglePause) {
    if (state_ == SurveyState::kSurveying)
      command = SurveyCommand::kPause;
    else if (state_ == SurveyState::kPaused)
      command = SurveyCommand::kResume;
    else
      return refuse("no survey is running: start one before pausing");
  }
  switch (command) {
    case SurveyCommand::kStart:
      if (survey_open()) return refuse("a survey is already running: stop it first");
      t.to = SurveyState::kSurveying;
      t.open_survey = true;
      break;
    case SurveyCommand::kStop:
      if (!survey_open()) return refuse("no survey is running");
      t.to = SurveyState::kStopped;
      t.close_survey = true;
      break;
    case SurveyCommand::kPause:
      if (state_ != SurveyState::kSurveying) return refuse("only a running survey can be paused");
      t.to = SurveyState::kPaused;
      break;
    case SurveyCommand::kResume:
      if (state_ != SurveyState::kPaused) return refuse("only a paused survey can be resumed");
      t.to = SurveyState::kSurveying;
      break;
    case SurveyCommand::kMark:
      if (!survey_open()) return refuse("marks belong to a survey: start one first");
      t.mark = true;
      break;
    case SurveyCommand::kTogglePause:
      break;  // resolved above
  }
  t.accepted = true;
  state_ = t.to;
  return t;
}

bool CommandForButton(SurveyState state, SurveyButton button, ButtonGesture gesture,
                      SurveyCommand* command) {
  const bool open = state == SurveyState::kSurveying || state == SurveyState::kPaused;
  switch (button) {
    case SurveyButton::kStartStop:
      if (gesture == ButtonGesture::kPress && !open) {
        *command = SurveyCommand::kStart;
        return true;
      }
      if (gesture == ButtonGesture::kLongPress && open) {
        *command = SurveyCommand::kStop;
        return true;
      }
      return false;
    case SurveyButton::kPause:
      if (!open || gesture != ButtonGesture::kPress) return false;
      *command = SurveyCommand::kTogglePause;
      return true;
    case SurveyButton::kMark:
      if (!open) return false;
      *command = SurveyCommand::kMark;
      return true;
  }
  return false;
}

LedIndication IndicationFor(SurveyState state, bool tracking_ok, bool fault) {
  if (fault) return LedIndication::kFault;
  if (!tracking_ok) return LedIndication::kLost;
  switch (state) {
    case SurveyState::kSurveying:
      return LedIndication::kSurveying;
    case SurveyState::kPaused:
      return LedIndication::kPaused;
    case SurveyState::kIdle:
    case SurveyState::kStopped:
      return LedIndication::kIdle;
  }
  return LedIndication::kIdle;
}

LedIndication IndicationFor(SurveyState state, bool tracking_ok, bool fault,
                            const LedGuidance& guidance) {
  const LedIndication base = IndicationFor(state, tracking_ok, fault);
  if (base != LedIndication::kSurveying) return base;
  if (guidance.too_fast) return LedIndication::kTooFast;
  if (guidance.too_close) return LedIndication::kTooClose;
  if (guidance.too_far) return LedIndication::kTooFar;
  if (guidance.storage_low) return LedIndication::kStorageLow;
  return base;
}

}  // namespace fathom
