// GpioPanel: the housing's buttons and status LED: debounced button events out, LED patterns in.
#pragma once

#include "drivers/gpio/button_debouncer.h"
#include "drivers/gpio/gpio_lines.h"
#include "drivers/gpio/led_pattern.h"

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace fathom {

// Counters of a panel since construction.
struct GpioPanelCounters {
  uint64_t edges = 0;           // raw edges read from the lines (bounces included)
  uint64_t events = 0;          // button events produced
  uint64_t events_dropped = 0;  // events discarded because nobody took them (queue full)
  bool failed = false;          // the lines failed; the panel thread stopped
};

// Buttons and the LED on GpioLines (libgpiod or the fake). Under water these buttons are the
// only controls, so the panel runs its own small thread that never waits on anything but the
// lines, and the daemon takes events from a bounded queue (capacity kQueueCapacity, oldest
// dropped and counted) without ever blocking the panel.
//
// Threads: Start/Stop from the owner; SetLedPattern, FlashLed, NextEvent, WaitEvent, Counters
// from any thread. Step() is the body of the panel thread, public so tests can drive the panel
// on a fake clock without the thread (then do not call Start).
class GpioPanel {
 public:
  static constexpr int kQueueCapacity = 32;
  static constexpr int64_t kMaxWaitNs = 20'000'000;  // LED/pattern changes take effect within

  // `lines` must have config.buttons.size() inputs and, if config.led.line >= 0, one output.
  GpioPanel(const GpioPanelConfig& config, std::unique_ptr<GpioLines> lines);
  ~GpioPanel();
  GpioPanel(const GpioPanel&) = delete;
  GpioPanel& operator=(const GpioPanel&) = delete;

  // Opens the configured lines (libgpiod's chip, or the fake's files when config.backend is
  // "fake"); nullptr and *error when it cannot.
  static std::unique_ptr<GpioPanel> Open(const GpioPanelConfig& config, std::string* error);

  void Start();
  void Stop();

  // One iteration: waits for edges until the next debounce/long-press/LED deadline (at most
  // kMaxWaitNs), feeds the debouncers, queues events, drives the LED. False once the lines
  // failed.
  bool Step();

  // The name of button `index` as configured ("record"), or "" when out of range.
  const std::string& button_name(int index) const;
  int num_buttons() const { return static_cast<int>(debouncers_.size()); }
  // The index of the button called `name`, or -1.
  int FindButton(const std::string& name) const;

  // The next queued event, if any (non-blocking).
  bool NextEvent(ButtonEvent* event);
  // Waits up to timeout_ms for an event.
  bool WaitEvent(int timeout_ms, ButtonEvent* event);

  void SetLedPattern(LedPattern pattern);
  // Overrides the LED for `cycles` cycles of `pattern`, then the set pattern again.
  void FlashLed(LedPattern pattern, int cycles);
  LedPattern led_pattern() const;

  GpioPanelCounters Counters() const;

 private:
  void Queue(const ButtonEvent& event);
  void DriveLed(int64_t now_ns);

  GpioPanelConfig config_;
  std::unique_ptr<GpioLines> lines_;
  std::vector<ButtonDebouncer> debouncers_;
  std::array<GpioEdge, 32> edges_{};

  mutable std::mutex mutex_;  // guards everything below
  std::condition_variable event_ready_;
  std::array<ButtonEvent, kQueueCapacity> queue_{};
  int queue_head_ = 0;
  int queue_count_ = 0;
  StatusLedState led_;
  bool led_on_ = false;
  bool led_known_ = false;
  GpioPanelCounters counters_;

  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace fathom
