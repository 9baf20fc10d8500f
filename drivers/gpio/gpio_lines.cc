// GpioLines: GpioConfig parsing and the fake lines used by tests.
#include "drivers/gpio/gpio_lines.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>

namespace fathom {
namespace {

// Reads an optional scalar `key` of `node` as T; false with *error on a bad value.
template <typename T>
bool ReadScalar(const YAML::Node& node, const char* key, const std::string& field,
                const char* expected, T* value, std::string* error) {
  const YAML::Node child = node[key];
  if (!child) return true;
  try {
    if (!child.IsScalar()) throw YAML::Exception(YAML::Mark(), "not a scalar");
    *value = child.as<T>();
    return true;
  } catch (const YAML::Exception&) {
    *error = field + ": expected " + expected + ", got '" +
             (child.IsScalar() ? child.Scalar() : std::string("a non-scalar")) + "'";
    return false;
  }
}

bool ReadLine(const YAML::Node& node, const std::string& field, int* line, std::string* error) {
  if (!ReadScalar(node, "line", field + ".line", "a line offset >= 0", line, error)) return false;
  if (node["line"] && *line < 0) {
    *error = field + ".line: expected a line offset >= 0, got " + std::to_string(*line);
    return false;
  }
  return true;
}

}  // namespace

bool ParseGpioConfig(const YAML::Node& node, const std::string& where, GpioConfig* config,
                     std::string* error) {
  *config = GpioConfig{};
  if (!node || node.IsNull()) return true;
  const std::string base = where + ": gpio";
  if (!node.IsMap()) {
    *error = base + ": expected a mapping (chip, buttons, led, ...)";
    return false;
  }
  config->enabled = true;
  if (!ReadScalar(node, "enabled", base + ".enabled", "true or false", &config->enabled, error) ||
      !ReadScalar(node, "chip", base + ".chip", "a gpiod chip name, path, label or number",
                  &config->chip, error) ||
      !ReadScalar(node, "consumer", base + ".consumer", "a name", &config->consumer, error) ||
      !ReadScalar(node, "debounce_ms", base + ".debounce_ms", "milliseconds", &config->debounce_ms,
                  error) ||
      !ReadScalar(node, "long_press_ms", base + ".long_press_ms", "milliseconds",
                  &config->long_press_ms, error) ||
      !ReadScalar(node, "acknowledge", base + ".acknowledge", "true or false", &config->acknowledge,
                  error)) {
    return false;
  }
  if (config->debounce_ms < 0 || config->debounce_ms > 1000) {
    *error = base + ".debounce_ms: expected 0..1000 ms, got " + std::to_string(config->debounce_ms);
    return false;
  }
  if (config->long_press_ms <= config->debounce_ms || config->long_press_ms > 60000) {
    *error = base + ".long_press_ms: expected more than debounce_ms and at most 60000 ms, got " +
             std::to_string(config->long_press_ms);
    return false;
  }
  if (const YAML::Node buttons = node["buttons"]) {
    if (!buttons.IsSequence()) {
      *error = base + ".buttons: expected a list of {name, line, active_low, bias}";
      return false;
    }
    for (size_t i = 0; i < buttons.size(); ++i) {
      const std::string field = base + ".buttons[" + std::to_string(i) + "]";
      const YAML::Node b = buttons[i];
      if (!b.IsMap()) {
        *error = field + ": expected a mapping {name, line, active_low, bias}";
        return false;
      }
      GpioButtonConfig button;
      if (!ReadScalar(b, "name", field + ".name", "a name", &button.name, error) ||
          !ReadLine(b, field, &button.line, error) ||
          !ReadScalar(b, "active_low", field + ".active_low", "true or false", &button.active_low,
                      error) ||
          !ReadScalar(b, "bias", field + ".bias", "pull-up, pull-down, disable or as-is",
                      &button.bias, error)) {
        return false;
      }
      if (button.name.empty()) {
        *error = field + ".name: expected a non-empty name (the action, e.g. record)";
        return false;
      }
      if (button.line < 0) {
        *error = field + ".line: missing; expected the line offset (BCM GPIO number)";
        return false;
      }
      if (button.bias != "pull-up" && button.bias != "pull-down" && button.bias != "disable" &&
          button.bias != "as-is") {
        *error = field + ".bias: expected pull-up, pull-down, disable or as-is, got '" +
                 button.bias + "'";
        return false;
      }
      for (const GpioButtonConfig& other : config->buttons) {
        if (other.line == button.line || other.name == button.name) {
          *error = field + ": line " + std::to_string(button.line) + " / name '" + button.name +
                   "' is already used by button '" + other.name + "'";
          return false;
        }
      }
      config->buttons.push_back(button);
    }
  }
  if (const YAML::Node led = node["led"]) {
    const std::string field = base + ".led";
    if (!led.IsMap()) {
      *error = field + ": expected a mapping {line, active_low}";
      return false;
    }
    if (!ReadLine(led, field, &config->led.line, error) ||
        !ReadScalar(led, "active_low", field + ".active_low", "true or false",
                    &config->led.active_low, error)) {
      return false;
    }
    for (const GpioButtonConfig& button : config->buttons) {
      if (button.line == config->led.line) {
        *error = field + ".line: line " + std::to_string(button.line) +
                 " is already used by button '" + button.name + "'";
        return false;
      }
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
