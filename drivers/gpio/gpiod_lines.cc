// GpioLines on a real gpiochip through libgpiod's 1.6 C API (Debian 12, Raspberry Pi OS
// bookworm). libgpiod 2 changed the whole API (line requests and settings objects); it is not
// supported here, see docs/hardware.md.
#include "drivers/gpio/gpio_lines.h"

#include <gpiod.h>
#include <poll.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace fathom {
namespace {

int64_t MonotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int BiasFlag(const std::string& bias) {
  if (bias == "pull-up") return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_UP;
  if (bias == "pull-down") return GPIOD_LINE_REQUEST_FLAG_BIAS_PULL_DOWN;
  if (bias == "disable") return GPIOD_LINE_REQUEST_FLAG_BIAS_DISABLE;
  return 0;  // as-is
}

class GpiodLines : public GpioLines {
 public:
  ~GpiodLines() override {
    for (gpiod_line* line : inputs_) gpiod_line_release(line);
    for (gpiod_line* line : outputs_) gpiod_line_release(line);
    if (chip_ != nullptr) gpiod_chip_close(chip_);
  }

  bool Open(const GpioPanelConfig& config, std::string* error) {
    chip_ = gpiod_chip_open_lookup(config.chip.c_str());
    if (chip_ == nullptr) {
      *error = "gpio.chip: cannot open gpiochip '" + config.chip + "' (" + std::strerror(errno) +
               "); `gpiodetect` lists the chips";
      return false;
    }
    consumer_ = config.consumer;
    for (const GpioButtonConfig& button : config.buttons) {
      gpiod_line* line = gpiod_chip_get_line(chip_, static_cast<unsigned>(button.line));
      gpiod_line_request_config request{};
      request.consumer = consumer_.c_str();
      request.request_type = GPIOD_LINE_REQUEST_EVENT_BOTH_EDGES;
      request.flags =
          (button.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0) | BiasFlag(button.bias);
      if (line == nullptr || gpiod_line_request(line, &request, 0) != 0) {
        *error = "gpio.buttons '" + button.name + "': cannot request line " +
                 std::to_string(button.line) + " of " + config.chip + " for edge events (" +
                 std::strerror(errno) + "; is it busy or out of range? see `gpioinfo`)";
        return false;
      }
      inputs_.push_back(line);
    }
    if (config.led.line >= 0) {
      gpiod_line* line = gpiod_chip_get_line(chip_, static_cast<unsigned>(config.led.line));
      gpiod_line_request_config request{};
      request.consumer = consumer_.c_str();
      request.request_type = GPIOD_LINE_REQUEST_DIRECTION_OUTPUT;
      request.flags = config.led.active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
      if (line == nullptr || gpiod_line_request(line, &request, 0) != 0) {
        *error = "gpio.led: cannot request line " + std::to_string(config.led.line) + " of " +
                 config.chip + " as an output (" + std::strerror(errno) + ")";
        return false;
      }
      outputs_.push_back(line);
    }
    fds_.resize(inputs_.size());
    for (size_t i = 0; i < inputs_.size(); ++i) {
      fds_[i].fd = gpiod_line_event_get_fd(inputs_[i]);
      fds_[i].events = POLLIN | POLLPRI;
    }
    return true;
  }

  int num_inputs() const override { return static_cast<int>(inputs_.size()); }
  int num_outputs() const override { return static_cast<int>(outputs_.size()); }

  bool ReadInput(int input) override { return gpiod_line_get_value(inputs_.at(input)) == 1; }

  int WaitEdges(int64_t deadline_ns, std::span<GpioEdge> edges) override {
    const int64_t wait_ns = std::max<int64_t>(0, deadline_ns - MonotonicNs());
    timespec timeout{static_cast<time_t>(wait_ns / 1'000'000'000),
                     static_cast<long>(wait_ns % 1'000'000'000)};
    for (pollfd& fd : fds_) fd.revents = 0;
    const int ready = ppoll(fds_.data(), fds_.size(), &timeout, nullptr);
    if (ready < 0) return errno == EINTR ? 0 : -1;
    if (ready == 0) return 0;
    int n = 0;
    gpiod_line_event events[16];
    for (size_t i = 0; i < fds_.size(); ++i) {
      if (fds_[i].revents & (POLLERR | POLLHUP | POLLNVAL)) return -1;
      if (!(fds_[i].revents & (POLLIN | POLLPRI))) continue;
      const int room = static_cast<int>(edges.size()) - n;
      if (room <= 0) break;  // the rest stay queued in the kernel for the next call
      const int count = gpiod_line_event_read_multiple(
          inputs_[i], events, static_cast<unsigned>(std::min<int>(room, 16)));
      if (count < 0) return -1;
      const int64_t now = MonotonicNs();
      for (int k = 0; k < count; ++k) {
        // Kernels since 5.7 stamp events on CLOCK_MONOTONIC, older ones on CLOCK_REALTIME:
        // trust the stamp only when it is plausible on the monotonic clock.
        int64_t t =
            static_cast<int64_t>(events[k].ts.tv_sec) * 1'000'000'000 + events[k].ts.tv_nsec;
        if (t > now || t < now - 5'000'000'000) t = now;
        // With ACTIVE_LOW requested, libgpiod reports the logical edge: rising = active.
        edges[n++] =
            GpioEdge{static_cast<int>(i), events[k].event_type == GPIOD_LINE_EVENT_RISING_EDGE, t};
      }
    }
    // Edges of different lines were read line by line; put them in time order.
    std::sort(edges.begin(), edges.begin() + n,
              [](const GpioEdge& a, const GpioEdge& b) { return a.t_ns < b.t_ns; });
    return n;
  }

  void SetOutput(int output, bool active) override {
    gpiod_line_set_value(outputs_.at(output), active ? 1 : 0);
  }

  int64_t NowNs() override { return MonotonicNs(); }

 private:
  gpiod_chip* chip_ = nullptr;
  std::string consumer_;
  std::vector<gpiod_line*> inputs_;
  std::vector<gpiod_line*> outputs_;
  std::vector<pollfd> fds_;
};

}  // namespace

std::unique_ptr<GpioLines> OpenGpiodLines(const GpioPanelConfig& config, std::string* error) {
  auto lines = std::make_unique<GpiodLines>();
  if (!lines->Open(config, error)) return nullptr;
  return lines;
}

}  // namespace fathom
