// FileGpioLines: GPIO lines simulated through two files of a folder (inputs read, outputs
// appended).
#include "drivers/gpio/file_gpio_lines.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <thread>
#include <vector>

namespace fathom {
namespace {

constexpr int64_t kPollNs = 2'000'000;

int64_t MonotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

class FileGpioLines : public GpioLines {
 public:
  FileGpioLines(const GpioPanelConfig& config, int input_fd, int output_fd)
      : input_fd_(input_fd),
        output_fd_(output_fd),
        led_line_(config.led.line),
        levels_(config.buttons.size(), false) {
    for (const GpioButtonConfig& b : config.buttons) button_lines_.push_back(b.line);
  }
  ~FileGpioLines() override {
    ::close(input_fd_);
    ::close(output_fd_);
  }

  int num_inputs() const override { return static_cast<int>(levels_.size()); }
  int num_outputs() const override { return led_line_ >= 0 ? 1 : 0; }
  bool ReadInput(int input) override { return levels_.at(input); }

  int WaitEdges(int64_t deadline_ns, std::span<GpioEdge> edges) override {
    while (true) {
      const int n = ReadEdges(edges);
      if (n != 0) return n;
      const int64_t now = MonotonicNs();
      if (now >= deadline_ns) return 0;
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::min(kPollNs, deadline_ns - now)));
    }
  }

  void SetOutput(int output, bool active) override {
    if (output != 0 || led_line_ < 0) return;
    const std::string line = std::to_string(MonotonicNs()) + " " + std::to_string(led_line_) + " " +
                             (active ? "1" : "0") + "\n";
    // One small append: a reader never sees half a line (O_APPEND).
    if (::write(output_fd_, line.data(), line.size()) < 0) {
      // Nothing to do: a test reading the file sees the gap.
    }
  }

  int64_t NowNs() override { return MonotonicNs(); }

 private:
  // Edges from the complete lines appended since the last read; -1 when the file failed.
  int ReadEdges(std::span<GpioEdge> edges) {
    int n = 0;
    while (n < static_cast<int>(edges.size())) {
      const size_t newline = pending_.find('\n');
      if (newline == std::string::npos) {
        char buffer[512];
        const ssize_t got = ::read(input_fd_, buffer, sizeof buffer);
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) return n > 0 ? n : -1;
        if (got == 0) break;  // nothing more yet
        pending_.append(buffer, static_cast<size_t>(got));
        continue;
      }
      std::istringstream text(pending_.substr(0, newline));
      pending_.erase(0, newline + 1);
      int line = -1, level = -1;
      if (!(text >> line >> level) || (level != 0 && level != 1)) continue;
      const auto it = std::find(button_lines_.begin(), button_lines_.end(), line);
      if (it == button_lines_.end()) continue;
      const int input = static_cast<int>(it - button_lines_.begin());
      levels_[input] = level == 1;
      edges[n++] = GpioEdge{input, level == 1, MonotonicNs()};
    }
    return n;
  }

  int input_fd_, output_fd_;
  int led_line_;
  std::vector<int> button_lines_;
  std::vector<bool> levels_;
  std::string pending_;  // read but not yet a whole line
};

}  // namespace

std::unique_ptr<GpioLines> OpenFileGpioLines(const GpioPanelConfig& config, const std::string& dir,
                                             std::string* error) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const std::string inputs = dir + "/inputs", outputs = dir + "/outputs";
  const int input_fd = ::open(inputs.c_str(), O_RDONLY | O_CREAT | O_CLOEXEC, 0644);
  if (input_fd < 0) {
    *error = "gpio.fake_dir: cannot open " + inputs + ": " + std::strerror(errno);
    return nullptr;
  }
  const int output_fd =
      ::open(outputs.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  if (output_fd < 0) {
    *error = "gpio.fake_dir: cannot open " + outputs + ": " + std::strerror(errno);
    ::close(input_fd);
    return nullptr;
  }
  return std::make_unique<FileGpioLines>(config, input_fd, output_fd);
}

}  // namespace fathom
