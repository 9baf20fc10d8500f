// LedPattern and StatusLedState: the status LED's blink patterns as a pure function of time.
#include "drivers/gpio/led_pattern.h"

#include <algorithm>
#include <array>
#include <span>

namespace fathom {
namespace {

constexpr int64_t kMs = 1'000'000;

// A pattern is a cycle of alternating on/off phases starting with "on", in milliseconds.
constexpr std::array<int64_t, 2> kSlow = {500, 500};
constexpr std::array<int64_t, 2> kFast = {100, 100};
constexpr std::array<int64_t, 4> kDouble = {100, 200, 100, 1100};
constexpr std::array<int64_t, 6> kTriple = {100, 200, 100, 200, 100, 1300};
constexpr std::array<int64_t, 2> kHeart = {50, 2950};
constexpr std::array<int64_t, 8> kQuad = {100, 200, 100, 200, 100, 200, 100, 1500};
constexpr std::array<int64_t, 2> kLong = {600, 1400};
constexpr std::array<int64_t, 4> kLongShortPhases = {600, 200, 100, 1100};
constexpr std::array<int64_t, 18> kSosPhases = {150, 150, 150, 150, 150, 450,    // · · ·
                                                450, 150, 450, 150, 450, 450,    // — — —
                                                150, 150, 150, 150, 150, 1500};  // · · ·

std::span<const int64_t> Phases(LedPattern pattern) {
  switch (pattern) {
    case LedPattern::kSlowBlink:
      return kSlow;
    case LedPattern::kFastBlink:
      return kFast;
    case LedPattern::kDoubleFlash:
      return kDouble;
    case LedPattern::kTripleFlash:
      return kTriple;
    case LedPattern::kHeartbeat:
      return kHeart;
    case LedPattern::kSos:
      return kSosPhases;
    case LedPattern::kQuadFlash:
      return kQuad;
    case LedPattern::kLongFlash:
      return kLong;
    case LedPattern::kLongShort:
      return kLongShortPhases;
    case LedPattern::kOff:
    case LedPattern::kSolid:
      break;
  }
  return {};
}

struct PatternName {
  LedPattern pattern;
  std::string_view name;
};
constexpr std::array<PatternName, 11> kNames = {{
    {LedPattern::kOff, "off"},
    {LedPattern::kSolid, "solid"},
    {LedPattern::kSlowBlink, "slow-blink"},
    {LedPattern::kFastBlink, "fast-blink"},
    {LedPattern::kDoubleFlash, "double-flash"},
    {LedPattern::kTripleFlash, "triple-flash"},
    {LedPattern::kHeartbeat, "heartbeat"},
    {LedPattern::kSos, "sos"},
    {LedPattern::kQuadFlash, "quad-flash"},
    {LedPattern::kLongFlash, "long-flash"},
    {LedPattern::kLongShort, "long-short"},
}};

}  // namespace

int64_t LedPatternPeriodNs(LedPattern pattern) {
  int64_t period_ms = 0;
  for (int64_t phase : Phases(pattern)) period_ms += phase;
  return period_ms * kMs;
}

bool LedPatternOn(LedPattern pattern, int64_t t_ns) {
  if (pattern == LedPattern::kOff) return false;
  if (pattern == LedPattern::kSolid) return true;
  const int64_t period = LedPatternPeriodNs(pattern);
  int64_t t = std::max<int64_t>(0, t_ns) % period;
  bool on = true;
  for (int64_t phase : Phases(pattern)) {
    if (t < phase * kMs) return on;
    t -= phase * kMs;
    on = !on;
  }
  return false;  // not reached: t < period
}

int64_t LedPatternNextChangeNs(LedPattern pattern, int64_t t_ns) {
  const int64_t period = LedPatternPeriodNs(pattern);
  if (period == 0) return INT64_MAX;
  t_ns = std::max<int64_t>(0, t_ns);
  const int64_t cycle_start = t_ns - t_ns % period;
  int64_t edge = cycle_start;
  for (int64_t phase : Phases(pattern)) {
    edge += phase * kMs;
    if (edge > t_ns) return edge;
  }
  return cycle_start + period;  // not reached
}

std::string_view LedPatternName(LedPattern pattern) {
  for (const PatternName& entry : kNames) {
    if (entry.pattern == pattern) return entry.name;
  }
  return "unknown";
}

bool ParseLedPattern(std::string_view name, LedPattern* pattern) {
  for (const PatternName& entry : kNames) {
    if (entry.name == name) {
      *pattern = entry.pattern;
      return true;
    }
  }
  return false;
}

void StatusLedState::SetPattern(LedPattern pattern, int64_t now_ns) {
  if (pattern == base_) return;
  base_ = pattern;
  base_start_ns_ = now_ns;
}

void StatusLedState::Flash(LedPattern pattern, int cycles, int64_t now_ns) {
  const int64_t period = LedPatternPeriodNs(pattern);
  if (cycles <= 0 || period == 0) {
    overlay_end_ns_ = now_ns;  // cancels any overlay
    return;
  }
  overlay_ = pattern;
  overlay_start_ns_ = now_ns;
  overlay_end_ns_ = now_ns + period * cycles;
}

LedPattern StatusLedState::Showing(int64_t now_ns) const {
  if (now_ns >= overlay_start_ns_ && now_ns < overlay_end_ns_) return overlay_;
  return base_;
}

bool StatusLedState::On(int64_t now_ns) const {
  if (now_ns >= overlay_start_ns_ && now_ns < overlay_end_ns_) {
    return LedPatternOn(overlay_, now_ns - overlay_start_ns_);
  }
  return LedPatternOn(base_, now_ns - base_start_ns_);
}

int64_t StatusLedState::NextChangeNs(int64_t now_ns) const {
  if (now_ns >= overlay_start_ns_ && now_ns < overlay_end_ns_) {
    const int64_t next =
        overlay_start_ns_ + LedPatternNextChangeNs(overlay_, now_ns - overlay_start_ns_);
    return std::min(next, overlay_end_ns_);
  }
  const int64_t next = LedPatternNextChangeNs(base_, now_ns - base_start_ns_);
  return next == INT64_MAX ? INT64_MAX : base_start_ns_ + next;
}

}  // namespace fathom
