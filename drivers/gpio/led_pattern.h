// LedPattern and StatusLedState: the status LED's blink patterns as a pure function of time.
#pragma once

#include <cstdint>
#include <string_view>

namespace fathom {

// What the one status LED on the housing says. Patterns are chosen to be told apart through a
// dome port in murky water by their rhythm alone, not by colour or brightness.
enum class LedPattern : uint8_t {
  kOff,
  kSolid,        // on
  kSlowBlink,    // 1 Hz, half on: idle, ready
  kFastBlink,    // 5 Hz, half on: busy / attention
  kDoubleFlash,  // two 100 ms flashes each 1.5 s: recording
  kTripleFlash,  // three 100 ms flashes each 2 s: tracking lost
  kHeartbeat,    // 50 ms flash each 3 s: alive, minimal power
  kSos,          // · · · — — — · · · then a pause: error, needs attention
  kQuadFlash,    // four 100 ms flashes each 2.5 s: too close (back off)
  kLongFlash,    // one 600 ms flash each 2 s: too far (come closer)
  kLongShort,    // a 600 ms and a 100 ms flash each 2 s: storage low
};

// Whether the LED is on `t_ns` after the pattern started (t_ns ≥ 0; negative counts as 0).
bool LedPatternOn(LedPattern pattern, int64_t t_ns);
// The length of one cycle of the pattern in ns (0 for kOff and kSolid, which never change).
int64_t LedPatternPeriodNs(LedPattern pattern);
// The first time > t_ns (since start) at which the LED level changes, or INT64_MAX if never.
int64_t LedPatternNextChangeNs(LedPattern pattern, int64_t t_ns);

// "off", "solid", "slow-blink", "fast-blink", "double-flash", "triple-flash", "heartbeat", "sos",
// "quad-flash", "long-flash", "long-short".
std::string_view LedPatternName(LedPattern pattern);
// Parses a name as above; false for an unknown one.
bool ParseLedPattern(std::string_view name, LedPattern* pattern);

// The LED's state over time: a base pattern, optionally overridden for a number of cycles by
// an acknowledgement pattern (e.g. a fast blink when a button press was taken, so a diver sees
// the device heard them), after which the base pattern resumes. Pure: fed with times.
class StatusLedState {
 public:
  // Switches the base pattern; it starts its cycle at `now_ns` unless it is already showing.
  void SetPattern(LedPattern pattern, int64_t now_ns);
  // Shows `pattern` for `cycles` cycles from `now_ns`, then the base pattern again.
  void Flash(LedPattern pattern, int cycles, int64_t now_ns);

  LedPattern pattern() const { return base_; }
  // The pattern showing at `now_ns` (the overlay while it lasts, else the base).
  LedPattern Showing(int64_t now_ns) const;
  bool On(int64_t now_ns) const;
  // The first time > now_ns at which On may change, or INT64_MAX.
  int64_t NextChangeNs(int64_t now_ns) const;

 private:
  LedPattern base_ = LedPattern::kOff;
  int64_t base_start_ns_ = 0;
  LedPattern overlay_ = LedPattern::kOff;
  int64_t overlay_start_ns_ = 0;
  int64_t overlay_end_ns_ = 0;  // overlay active in [start, end)
};

}  // namespace fathom
