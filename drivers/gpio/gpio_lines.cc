// GpioLines: GpioPanelConfig checks and the fake lines used by tests.
#include "drivers/gpio/gpio_lines.h"

#include <algorithm>

namespace fathom {

bool ValidateGpioPanelConfig(const GpioPanelConfig& config, std::string* error) {
  if (config.backend != "gpiod" && config.backend != "fake") {
    *error = "gpio.backend: expected gpiod or fake, got '" + config.backend + "'";
    return false;
  }
  if (config.backend == "fake" && config.fake_dir.empty()) {
    *error = "gpio.fake_dir: expected the folder of the fake lines' files (gpio.backend: fake)";
    return false;
  }
  if (config.debounce_ms < 0 || config.debounce_ms > 1000) {
    *error = "gpio.debounce_ms: expected 0..1000 ms, got " + std::to_string(config.debounce_ms);
    return false;
  }
  if (config.long_press_ms <= config.debounce_ms || config.long_press_ms > 60000) {
    *error = "gpio.long_press_ms: expected more than debounce_ms and at most 60000 ms, got " +
             std::to_string(config.long_press_ms);
    return false;
  }
  for (size_t i = 0; i < config.buttons.size(); ++i) {
    const GpioButtonConfig& button = config.buttons[i];
    const std::string field = "gpio.buttons[" + std::to_string(i) + "] '" + button.name + "'";
    if (button.name.empty()) {
      *error = "gpio.buttons[" + std::to_string(i) + "]: expected a non-empty name (the action)";
      return false;
    }
    if (button.line < 0) {
      *error = field + ": expected a line offset >= 0, got " + std::to_string(button.line);
      return false;
    }
    if (button.bias != "pull-up" && button.bias != "pull-down" && button.bias != "disable" &&
        button.bias != "as-is") {
      *error = field + ": bias: expected pull-up, pull-down, disable or as-is, got '" +
               button.bias + "'";
      return false;
    }
    for (size_t j = 0; j < i; ++j) {
      const GpioButtonConfig& other = config.buttons[j];
      if (other.line == button.line) {
        *error = field + ": line " + std::to_string(button.line) + " is already used by button '" +
                 other.name + "'";
        return false;
      }
      if (other.name == button.name) {
        *error = field + ": the name is already used by the button on line " +
                 std::to_string(other.line);
        return false;
      }
    }
    if (button.line == config.led.line) {
      *error = "gpio.led: line " + std::to_string(button.line) + " is already used by button '" +
               button.name + "'";
      return false;
    }
  }
  return true;
}

FakeGpioLines::FakeGpioLines(int num_inputs, int num_outputs, int64_t start_ns)
    : now_ns_(start_ns), inputs_(num_inputs, false), outputs_(num_outputs, false) {}

void FakeGpioLines::ScheduleEdge(int input, bool active, int64_t t_ns) {
  std::lock_guard lock(mutex_);
  const GpioEdge edge{input, active, t_ns};
  auto it = std::upper_bound(scheduled_.begin(), scheduled_.end(), edge,
                             [](const GpioEdge& a, const GpioEdge& b) { return a.t_ns < b.t_ns; });
  scheduled_.insert(it, edge);
}

void FakeGpioLines::SchedulePress(int input, int64_t t_ns, int64_t hold_ns, int bounces,
                                  int64_t bounce_ns) {
  // Contact bounce: the level flips `bounces` times after each edge before it settles.
  auto edge_with_bounce = [&](int64_t t, bool active) {
    ScheduleEdge(input, active, t);
    for (int i = 0; i < bounces; ++i) {
      const bool level = (i % 2 == 0) ? !active : active;
      ScheduleEdge(input, level, t + (i + 1) * bounce_ns);
    }
    if (bounces % 2 == 1) ScheduleEdge(input, active, t + (bounces + 1) * bounce_ns);
  };
  edge_with_bounce(t_ns, true);
  edge_with_bounce(t_ns + hold_ns, false);
}

std::vector<FakeGpioLines::OutputChange> FakeGpioLines::output_log() const {
  std::lock_guard lock(mutex_);
  return log_;
}

bool FakeGpioLines::output(int output) const {
  std::lock_guard lock(mutex_);
  return outputs_.at(output);
}

void FakeGpioLines::Fail() {
  std::lock_guard lock(mutex_);
  fail_ = true;
}

bool FakeGpioLines::ReadInput(int input) {
  std::lock_guard lock(mutex_);
  return inputs_.at(input);
}

int FakeGpioLines::WaitEdges(int64_t deadline_ns, std::span<GpioEdge> edges) {
  std::lock_guard lock(mutex_);
  if (fail_) return -1;
  int n = 0;
  // Deliver the edges of the earliest instant due (a real chip delivers what is queued).
  if (!scheduled_.empty() && scheduled_.front().t_ns <= deadline_ns) {
    const int64_t t = std::max(now_ns_, scheduled_.front().t_ns);
    while (!scheduled_.empty() && n < static_cast<int>(edges.size()) &&
           scheduled_.front().t_ns <= t) {
      GpioEdge edge = scheduled_.front();
      scheduled_.pop_front();
      edge.t_ns = std::max(edge.t_ns, now_ns_);
      inputs_.at(edge.input) = edge.active;
      edges[n++] = edge;
    }
    now_ns_ = t;
    return n;
  }
  now_ns_ = std::max(now_ns_, deadline_ns);
  return 0;
}

void FakeGpioLines::SetOutput(int output, bool active) {
  std::lock_guard lock(mutex_);
  if (outputs_.at(output) == active) return;
  outputs_.at(output) = active;
  log_.push_back({now_ns_, output, active});
}

int64_t FakeGpioLines::NowNs() {
  std::lock_guard lock(mutex_);
  return now_ns_;
}

}  // namespace fathom
