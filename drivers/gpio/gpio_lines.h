// GpioLines: the hardware seam of the GPIO panel (input edges, output levels, the clock), with
// GpioPanelConfig (which lines the panel uses) and a fake for tests.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace fathom {

// One button (a reed switch or push button to ground) on a GPIO line.
struct GpioButtonConfig {
  std::string name;              // what the firmware maps to an action: "record", "mark", ...
  int line = -1;                 // line offset on the chip (BCM GPIO number on a Raspberry Pi)
  bool active_low = true;        // pressed pulls the line to ground
  std::string bias = "pull-up";  // "pull-up", "pull-down", "disable", "as-is"
};

// An output line: the status LED.
struct GpioOutputConfig {
  int line = -1;  // -1: none
  bool active_low = false;
};

// Which chip and lines a panel drives. fathom.yaml's gpio section (firmware/app/config.h,
// GpioConfig) is turned into this by the daemon: one button per configured line, named by its
// action ("start_stop", "pause", "mark"), and the LED.
struct GpioPanelConfig {
  // "gpiod": the chip through libgpiod; "fake": lines simulated through the files of
  // `fake_dir` (drivers/gpio/file_gpio_lines.h), for end-to-end tests without a chip.
  std::string backend = "gpiod";
  std::string fake_dir;
  // gpiod chip: a name ("gpiochip0"), a path ("/dev/gpiochip4"), a label ("pinctrl-rp1") or
  // a number. Raspberry Pi 4: gpiochip0. Raspberry Pi 5: the header is on the RP1, whose chip
  // is gpiochip4 on kernels before 6.6.45 and gpiochip0 after: the label "pinctrl-rp1" works
  // on both.
  std::string chip = "gpiochip0";
  std::string consumer = "fathomd";  // shown by gpioinfo
  int64_t debounce_ms = 30;
  int64_t long_press_ms = 1500;
  bool acknowledge = true;  // flash the LED when a press is taken
  std::vector<GpioButtonConfig> buttons;
  GpioOutputConfig led;
};

// Checks names, lines, bias and times; false with one sentence in *error naming the field,
// e.g. "gpio.buttons[1] 'mark': line 17 is already used by button 'start_stop'".
bool ValidateGpioPanelConfig(const GpioPanelConfig& config, std::string* error);

// A level change of an input, as the active (pressed) state, stamped on the monotonic clock.
struct GpioEdge {
  int input = 0;  // index into the configured buttons
  bool active = false;
  int64_t t_ns = 0;
};

// The lines a panel drives. Inputs are the configured buttons in order; output 0 is the LED.
// Levels are logical (active-low already applied). Threads: one thread at a time.
class GpioLines {
 public:
  virtual ~GpioLines() = default;
  virtual int num_inputs() const = 0;
  virtual int num_outputs() const = 0;
  // The input's current logical level.
  virtual bool ReadInput(int input) = 0;
  // Waits until `deadline_ns` (monotonic) or the first edges, whichever comes first; writes up
  // to edges.size() edges in time order and returns how many (0 at the deadline), or -1 when
  // the lines failed (the panel then stops).
  virtual int WaitEdges(int64_t deadline_ns, std::span<GpioEdge> edges) = 0;
  virtual void SetOutput(int output, bool active) = 0;
  // The clock of edge times (CLOCK_MONOTONIC for real lines).
  virtual int64_t NowNs() = 0;
};

// Opens `config.chip` and requests the configured lines through libgpiod (1.6 API): inputs
// for both-edge events with the configured bias, the LED as an output (initially off).
// Returns nullptr and one sentence in *error when the chip or a line is missing or busy, or
// when this build has no libgpiod.
std::unique_ptr<GpioLines> OpenGpiodLines(const GpioPanelConfig& config, std::string* error);

// In-memory lines on a simulated clock, for tests: edges are scheduled ahead of time and
// delivered by WaitEdges, which moves the clock to the edge (or to the deadline when there is
// none), so a test runs a minute of button presses in microseconds. Thread-safe.
class FakeGpioLines : public GpioLines {
 public:
  FakeGpioLines(int num_inputs, int num_outputs, int64_t start_ns = 0);

  // Input `input` becomes `active` at `t_ns` (times of one input must be scheduled in order).
  void ScheduleEdge(int input, bool active, int64_t t_ns);
  // A press with contact bounce: `bounces` extra toggles `bounce_ns` apart around each edge,
  // pressed from t_ns for hold_ns.
  void SchedulePress(int input, int64_t t_ns, int64_t hold_ns, int bounces = 0,
                     int64_t bounce_ns = 1'000'000);
  // Every output change so far: (time, output, level).
  struct OutputChange {
    int64_t t_ns;
    int output;
    bool active;
  };
  std::vector<OutputChange> output_log() const;
  bool output(int output) const;
  // Makes the next WaitEdges fail (a chip that went away).
  void Fail();

  int num_inputs() const override { return static_cast<int>(inputs_.size()); }
  int num_outputs() const override { return static_cast<int>(outputs_.size()); }
  bool ReadInput(int input) override;
  int WaitEdges(int64_t deadline_ns, std::span<GpioEdge> edges) override;
  void SetOutput(int output, bool active) override;
  int64_t NowNs() override;

 private:
  mutable std::mutex mutex_;
  int64_t now_ns_;
  std::vector<bool> inputs_;
  std::vector<bool> outputs_;
  std::deque<GpioEdge> scheduled_;  // sorted by time
  std::vector<OutputChange> log_;
  bool fail_ = false;
};

}  // namespace fathom
