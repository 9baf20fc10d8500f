// ButtonDebouncer: turns a bouncing switch level into press, click and long-press events.
#include "drivers/gpio/button_debouncer.h"

#include <algorithm>
#include <cassert>

namespace fathom {

ButtonDebouncer::ButtonDebouncer(DebounceOptions options, int button, bool initially_pressed)
    : options_(options),
      button_(button),
      raw_(initially_pressed),
      stable_(initially_pressed),
      // A button held at start-up must not fire a long press as if it had just been pressed.
      long_fired_(initially_pressed) {
  options_.debounce_ns = std::max<int64_t>(0, options_.debounce_ns);
  options_.long_press_ns = std::max<int64_t>(1, options_.long_press_ns);
}

void ButtonDebouncer::Emit(ButtonEventType type, int64_t t_ns, Events* events) const {
  assert(events->count < kMaxEvents);
  events->events[events->count++] = ButtonEvent{type, button_, t_ns};
}

ButtonDebouncer::Events ButtonDebouncer::Update(int64_t t_ns, bool pressed) {
  Events events;
  t_ns = std::max(t_ns, last_t_ns_);
  last_t_ns_ = t_ns;

  // 1. A pending raw change that has held for the debounce time settles, at its settle time.
  if (raw_ != stable_ && raw_since_ns_ + options_.debounce_ns <= t_ns) {
    const int64_t settle_ns = raw_since_ns_ + options_.debounce_ns;
    if (stable_ && !long_fired_ && pressed_since_ns_ + options_.long_press_ns <= settle_ns) {
      // The long press came first (held long enough before the release settled).
      long_fired_ = true;
      Emit(ButtonEventType::kLongPress, pressed_since_ns_ + options_.long_press_ns, &events);
    }
    stable_ = raw_;
    if (stable_) {
      pressed_since_ns_ = settle_ns;
      long_fired_ = false;
      Emit(ButtonEventType::kDown, settle_ns, &events);
    } else {
      Emit(ButtonEventType::kUp, settle_ns, &events);
      if (!long_fired_) Emit(ButtonEventType::kClick, settle_ns, &events);
    }
  }
  // 2. Held long enough by now (the raw level may be bouncing towards a release that has not
  // settled; until it settles the button still counts as held).
  if (stable_ && !long_fired_ && pressed_since_ns_ + options_.long_press_ns <= t_ns) {
    long_fired_ = true;
    Emit(ButtonEventType::kLongPress, pressed_since_ns_ + options_.long_press_ns, &events);
  }
  // 3. The new raw level starts its debounce window.
  if (pressed != raw_) {
    raw_ = pressed;
    raw_since_ns_ = t_ns;
  }
  return events;
}

int64_t ButtonDebouncer::NextDeadline() const {
  int64_t deadline = INT64_MAX;
  if (raw_ != stable_) deadline = raw_since_ns_ + options_.debounce_ns;
  if (stable_ && !long_fired_) {
    deadline = std::min(deadline, pressed_since_ns_ + options_.long_press_ns);
  }
  return deadline;
}

const char* ButtonEventName(ButtonEventType type) {
  switch (type) {
    case ButtonEventType::kDown:
      return "down";
    case ButtonEventType::kUp:
      return "up";
    case ButtonEventType::kClick:
      return "click";
    case ButtonEventType::kLongPress:
      return "long-press";
  }
  return "unknown";
}

}  // namespace fathom
