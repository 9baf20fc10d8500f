// ButtonDebouncer: turns a bouncing switch level into press, click and long-press events.
#pragma once

#include <array>
#include <cstdint>

namespace fathom {

enum class ButtonEventType : uint8_t {
  kDown,       // the press was accepted (level stable for the debounce time)
  kUp,         // the release was accepted
  kClick,      // released before the long-press time: a short press
  kLongPress,  // still held at the long-press time (fires while held; no kClick follows)
};

// One event of one button, at the time the debounced state changed (not when it was noticed).
struct ButtonEvent {
  ButtonEventType type = ButtonEventType::kDown;
  int button = 0;  // index of the button on its panel
  int64_t t_ns = 0;
};

struct DebounceOptions {
  int64_t debounce_ns = 30'000'000;       // the level must hold this long to count
  int64_t long_press_ns = 1'500'000'000;  // held (debounced) this long = long press
};

// A pure state machine fed with (time, raw level) samples or edges; no clock, no I/O, so it is
// tested with made-up times. A level change counts once the raw level has stayed the same for
// debounce_ns; the event carries that settle time (edge time + debounce_ns), however late the
// next Update arrives. Both press and release are delayed by the same debounce, so a long
// press is exactly "raw level held for long_press_ns". Times must not go backwards (earlier
// times are treated as the latest time seen).
//
// Reed switches under water bounce for a few milliseconds and can chatter when the magnet
// sits at the edge of its range; a 30 ms debounce rejects both without feeling sluggish.
class ButtonDebouncer {
 public:
  // At most this many events come out of one Update.
  static constexpr int kMaxEvents = 3;
  struct Events {
    std::array<ButtonEvent, kMaxEvents> events{};
    int count = 0;
    const ButtonEvent* begin() const { return events.data(); }
    const ButtonEvent* end() const { return events.data() + count; }
  };

  explicit ButtonDebouncer(DebounceOptions options = {}, int button = 0,
                           bool initially_pressed = false);

  // The raw level (`pressed` after any active-low inversion) is `pressed` from `t_ns` on.
  // Returns the events whose time is ≤ t_ns, in time order.
  Events Update(int64_t t_ns, bool pressed);
  // Lets time pass with the level unchanged (for the long press and the debounce to settle).
  Events Advance(int64_t t_ns) { return Update(t_ns, raw_); }

  // The debounced state.
  bool pressed() const { return stable_; }
  // The earliest time at which Advance could produce an event, or INT64_MAX if none can
  // happen before the raw level changes: lets a driver sleep until exactly then.
  int64_t NextDeadline() const;

 private:
  void Emit(ButtonEventType type, int64_t t_ns, Events* events) const;

  DebounceOptions options_;
  int button_;
  bool raw_;
  int64_t raw_since_ns_ = 0;  // when raw_ last changed
  bool stable_;
  int64_t pressed_since_ns_ = 0;  // when stable_ became true
  bool long_fired_ = false;
  int64_t last_t_ns_ = INT64_MIN;
};

// "down", "up", "click", "long-press".
const char* ButtonEventName(ButtonEventType type);

}  // namespace fathom
