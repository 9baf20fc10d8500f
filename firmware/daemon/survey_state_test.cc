#include "firmware/daemon/survey_state.h"

#include <gtest/gtest.h>

namespace fathom {
namespace {

TEST(SurveyStateMachineTest, FullLifecycle) {
  SurveyStateMachine m;
  EXPECT_EQ(m.state(), SurveyState::kIdle);
  EXPECT_FALSE(m.saving());

  auto t = m.Apply(SurveyCommand::kStart);
  EXPECT_TRUE(t.accepted);
  EXPECT_TRUE(t.open_survey);
  EXPECT_TRUE(m.saving());

  t = m.Apply(SurveyCommand::kTogglePause);
  EXPECT_TRUE(t.accepted);
  EXPECT_EQ(m.state(), SurveyState::kPaused);
  EXPECT_FALSE(m.saving());
  EXPECT_TRUE(m.survey_open());

  t = m.Apply(SurveyCommand::kMark);
  EXPECT_TRUE(t.accepted);
  EXPECT_TRUE(t.mark);
  EXPECT_EQ(m.state(), SurveyState::kPaused);

  t = m.Apply(SurveyCommand::kResume);
  EXPECT_EQ(m.state(), SurveyState::kSurveying);

  t = m.Apply(SurveyCommand::kStop);
  EXPECT_TRUE(t.close_survey);
  EXPECT_EQ(m.state(), SurveyState::kStopped);

  t = m.Apply(SurveyCommand::kStart);  // a second survey opens a new folder
  EXPECT_TRUE(t.open_survey);
  EXPECT_EQ(t.from, SurveyState::kStopped);
}

TEST(SurveyStateMachineTest, RefusedCommandsSayWhyAndChangeNothing) {
  SurveyStateMachine m;
  for (SurveyCommand c : {SurveyCommand::kStop, SurveyCommand::kPause, SurveyCommand::kResume,
                          SurveyCommand::kTogglePause, SurveyCommand::kMark}) {
    const auto t = m.Apply(c);
    EXPECT_FALSE(t.accepted) << SurveyCommandName(c);
    EXPECT_FALSE(t.reason.empty());
    EXPECT_FALSE(t.open_survey || t.close_survey || t.mark);
    EXPECT_EQ(m.state(), SurveyState::kIdle);
  }
  m.Apply(SurveyCommand::kStart);
  const auto again = m.Apply(SurveyCommand::kStart);
  EXPECT_FALSE(again.accepted);
  EXPECT_NE(again.reason.find("already"), std::string::npos);
  EXPECT_FALSE(m.Apply(SurveyCommand::kResume).accepted);
}

TEST(SurveyStateMachineTest, ButtonsNeedALongPressToStop) {
  SurveyCommand c;
  EXPECT_TRUE(
      CommandForButton(SurveyState::kIdle, SurveyButton::kStartStop, ButtonGesture::kPress, &c));
  EXPECT_EQ(c, SurveyCommand::kStart);
  // A brush against the switch while surveying does nothing.
  EXPECT_FALSE(CommandForButton(SurveyState::kSurveying, SurveyButton::kStartStop,
                                ButtonGesture::kPress, &c));
  EXPECT_TRUE(CommandForButton(SurveyState::kSurveying, SurveyButton::kStartStop,
                               ButtonGesture::kLongPress, &c));
  EXPECT_EQ(c, SurveyCommand::kStop);
  EXPECT_TRUE(
      CommandForButton(SurveyState::kPaused, SurveyButton::kPause, ButtonGesture::kPress, &c));
  EXPECT_EQ(c, SurveyCommand::kTogglePause);
  EXPECT_FALSE(
      CommandForButton(SurveyState::kIdle, SurveyButton::kMark, ButtonGesture::kPress, &c));
  EXPECT_TRUE(
      CommandForButton(SurveyState::kSurveying, SurveyButton::kMark, ButtonGesture::kPress, &c));
  EXPECT_EQ(c, SurveyCommand::kMark);
}

TEST(SurveyStateMachineTest, LedPriorityFaultThenLostThenState) {
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, true), LedIndication::kFault);
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, false, false), LedIndication::kLost);
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false), LedIndication::kSurveying);
  EXPECT_EQ(IndicationFor(SurveyState::kPaused, true, false), LedIndication::kPaused);
  EXPECT_EQ(IndicationFor(SurveyState::kStopped, true, false), LedIndication::kIdle);
}

TEST(SurveyStateMachineTest, LedGuidanceOnlyWhileSurveyingAndTracking) {
  LedGuidance all;
  all.too_close = all.too_far = all.too_fast = all.storage_low = true;
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, true, all), LedIndication::kFault);
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, false, false, all), LedIndication::kLost);
  EXPECT_EQ(IndicationFor(SurveyState::kPaused, true, false, all), LedIndication::kPaused);
  EXPECT_EQ(IndicationFor(SurveyState::kIdle, true, false, all), LedIndication::kIdle);
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false, all), LedIndication::kTooFast);
  LedGuidance g;
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false, g), LedIndication::kSurveying);
  g.storage_low = true;
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false, g), LedIndication::kStorageLow);
  g.too_far = true;
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false, g), LedIndication::kTooFar);
  g.too_close = true;
  EXPECT_EQ(IndicationFor(SurveyState::kSurveying, true, false, g), LedIndication::kTooClose);
}

TEST(SurveyStateMachineTest, CommandNamesRoundTrip) {
  for (SurveyCommand c :
       {SurveyCommand::kStart, SurveyCommand::kStop, SurveyCommand::kPause, SurveyCommand::kResume,
        SurveyCommand::kTogglePause, SurveyCommand::kMark}) {
    SurveyCommand parsed;
    ASSERT_TRUE(ParseSurveyCommand(SurveyCommandName(c), &parsed));
    EXPECT_EQ(parsed, c);
  }
  SurveyCommand parsed;
  EXPECT_FALSE(ParseSurveyCommand("explode", &parsed));
  EXPECT_EQ(SurveyStateName(SurveyState::kPaused), "paused");
}

}  // namespace
}  // namespace fathom
