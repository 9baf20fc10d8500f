// Tests of the LED patterns and of StatusLedState's acknowledgement overlay.
#include "drivers/gpio/led_pattern.h"

#include <gtest/gtest.h>

#include <vector>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;

const std::vector<LedPattern> kAll = {
    LedPattern::kOff,       LedPattern::kSolid,       LedPattern::kSlowBlink,
    LedPattern::kFastBlink, LedPattern::kDoubleFlash, LedPattern::kTripleFlash,
    LedPattern::kHeartbeat, LedPattern::kSos,         LedPattern::kQuadFlash,
    LedPattern::kLongFlash, LedPattern::kLongShort};

// Number of off→on transitions in one period, sampled each millisecond.
int FlashesPerPeriod(LedPattern pattern) {
  const int64_t period = LedPatternPeriodNs(pattern);
  int flashes = 0;
  bool prev = LedPatternOn(pattern, period - kMs);
  for (int64_t t = 0; t < period; t += kMs) {
    const bool on = LedPatternOn(pattern, t);
    if (on && !prev) ++flashes;
    prev = on;
  }
  return flashes;
}

double DutyCycle(LedPattern pattern) {
  const int64_t period = LedPatternPeriodNs(pattern);
  int on = 0, n = 0;
  for (int64_t t = 0; t < period; t += kMs, ++n) on += LedPatternOn(pattern, t);
  return static_cast<double>(on) / n;
}

TEST(LedPatternTest, SteadyPatterns) {
  for (int64_t t : {int64_t{0}, 123 * kMs, int64_t{1} << 50}) {
    EXPECT_FALSE(LedPatternOn(LedPattern::kOff, t));
    EXPECT_TRUE(LedPatternOn(LedPattern::kSolid, t));
  }
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kOff), 0);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kSolid), 0);
  EXPECT_EQ(LedPatternNextChangeNs(LedPattern::kSolid, 5), INT64_MAX);
}

TEST(LedPatternTest, RhythmsAreAsDocumented) {
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kSlowBlink), 1000 * kMs);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kFastBlink), 200 * kMs);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kDoubleFlash), 1500 * kMs);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kTripleFlash), 2000 * kMs);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kHeartbeat), 3000 * kMs);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kSlowBlink), 1);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kFastBlink), 1);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kDoubleFlash), 2);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kTripleFlash), 3);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kHeartbeat), 1);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kSos), 9);
  // The guidance patterns (too close, too far, storage low) differ from each other and from the
  // survey's by their flash count or flash length, so a diver tells them apart by rhythm alone.
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kQuadFlash), 2500 * kMs);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kQuadFlash), 4);
  EXPECT_EQ(LedPatternPeriodNs(LedPattern::kLongFlash), 2000 * kMs);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kLongFlash), 1);
  EXPECT_DOUBLE_EQ(DutyCycle(LedPattern::kLongFlash), 0.3);
  EXPECT_EQ(FlashesPerPeriod(LedPattern::kLongShort), 2);
  EXPECT_TRUE(LedPatternOn(LedPattern::kLongShort, 599 * kMs));
  EXPECT_FALSE(LedPatternOn(LedPattern::kLongShort, 700 * kMs));
  EXPECT_TRUE(LedPatternOn(LedPattern::kLongShort, 850 * kMs));
  EXPECT_DOUBLE_EQ(DutyCycle(LedPattern::kSlowBlink), 0.5);
  EXPECT_DOUBLE_EQ(DutyCycle(LedPattern::kFastBlink), 0.5);
  // Every pattern starts its cycle with the LED on, so a change is visible at once.
  for (LedPattern p : kAll) {
    if (p != LedPattern::kOff) {
      EXPECT_TRUE(LedPatternOn(p, 0)) << LedPatternName(p);
    }
  }
  EXPECT_TRUE(LedPatternOn(LedPattern::kDoubleFlash, 99 * kMs));
  EXPECT_FALSE(LedPatternOn(LedPattern::kDoubleFlash, 100 * kMs));
  EXPECT_TRUE(LedPatternOn(LedPattern::kDoubleFlash, 300 * kMs));
  EXPECT_FALSE(LedPatternOn(LedPattern::kDoubleFlash, 400 * kMs));
  EXPECT_FALSE(LedPatternOn(LedPattern::kDoubleFlash, 1499 * kMs));
  EXPECT_TRUE(LedPatternOn(LedPattern::kDoubleFlash, 1500 * kMs));  // next cycle
  EXPECT_TRUE(LedPatternOn(LedPattern::kSlowBlink, -5));            // negative = start
}

TEST(LedPatternTest, NextChangeIsExactlyWhereTheLevelFlips) {
  for (LedPattern p : kAll) {
    const int64_t period = LedPatternPeriodNs(p);
    if (period == 0) continue;
    int64_t t = 0;
    int changes = 0;
    while (t < 3 * period) {
      const int64_t next = LedPatternNextChangeNs(p, t);
      ASSERT_GT(next, t);
      // Constant up to next, different at next.
      for (int64_t s = t; s < next; s += kMs) {
        ASSERT_EQ(LedPatternOn(p, s), LedPatternOn(p, t)) << LedPatternName(p) << " at " << s;
      }
      ASSERT_EQ(LedPatternOn(p, next - 1), LedPatternOn(p, t));
      ASSERT_NE(LedPatternOn(p, next), LedPatternOn(p, t)) << LedPatternName(p) << " at " << next;
      t = next;
      ++changes;
    }
    EXPECT_EQ(changes, 3 * 2 * FlashesPerPeriod(p)) << LedPatternName(p);
  }
}

TEST(LedPatternTest, NamesRoundTrip) {
  for (LedPattern p : kAll) {
    LedPattern parsed = LedPattern::kOff;
    ASSERT_TRUE(ParseLedPattern(LedPatternName(p), &parsed)) << LedPatternName(p);
    EXPECT_EQ(parsed, p);
  }
  LedPattern untouched = LedPattern::kSos;
  EXPECT_FALSE(ParseLedPattern("disco", &untouched));
  EXPECT_EQ(untouched, LedPattern::kSos);
  EXPECT_EQ(LedPatternName(LedPattern::kDoubleFlash), "double-flash");
}

TEST(StatusLedStateTest, PatternStartsItsCycleWhenSet) {
  StatusLedState led;
  EXPECT_FALSE(led.On(0));
  EXPECT_EQ(led.NextChangeNs(0), INT64_MAX);
  led.SetPattern(LedPattern::kSlowBlink, 10'250 * kMs);
  EXPECT_TRUE(led.On(10'250 * kMs));
  EXPECT_FALSE(led.On(10'750 * kMs));
  EXPECT_EQ(led.NextChangeNs(10'250 * kMs), 10'750 * kMs);
  // Setting the same pattern again keeps its phase (no visible restart).
  led.SetPattern(LedPattern::kSlowBlink, 10'800 * kMs);
  EXPECT_FALSE(led.On(10'800 * kMs));
  led.SetPattern(LedPattern::kSolid, 11'000 * kMs);
  EXPECT_TRUE(led.On(11'600 * kMs));
  EXPECT_EQ(led.NextChangeNs(11'600 * kMs), INT64_MAX);
}

TEST(StatusLedStateTest, FlashOverridesThenBaseResumes) {
  StatusLedState led;
  led.SetPattern(LedPattern::kSolid, 0);
  led.Flash(LedPattern::kFastBlink, 2, 1000 * kMs);  // 400 ms
  EXPECT_EQ(led.Showing(999 * kMs), LedPattern::kSolid);
  EXPECT_EQ(led.Showing(1000 * kMs), LedPattern::kFastBlink);
  EXPECT_TRUE(led.On(1000 * kMs));
  EXPECT_FALSE(led.On(1100 * kMs));
  EXPECT_TRUE(led.On(1200 * kMs));
  EXPECT_FALSE(led.On(1300 * kMs));
  EXPECT_EQ(led.NextChangeNs(1300 * kMs), 1400 * kMs);  // overlay end
  EXPECT_EQ(led.Showing(1400 * kMs), LedPattern::kSolid);
  EXPECT_TRUE(led.On(1400 * kMs));
  EXPECT_EQ(led.pattern(), LedPattern::kSolid);
  // A pattern set during a flash shows once the flash ends.
  led.Flash(LedPattern::kFastBlink, 1, 2000 * kMs);
  led.SetPattern(LedPattern::kOff, 2050 * kMs);
  EXPECT_TRUE(led.On(2050 * kMs));
  EXPECT_FALSE(led.On(2200 * kMs));
  // Flash with zero cycles cancels a running flash.
  led.Flash(LedPattern::kSos, 3, 3000 * kMs);
  EXPECT_TRUE(led.On(3000 * kMs));
  led.Flash(LedPattern::kSos, 0, 3010 * kMs);
  EXPECT_FALSE(led.On(3010 * kMs));
}

}  // namespace
}  // namespace fathom
