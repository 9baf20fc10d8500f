// GpioPanel: the housing's buttons and status LED: debounced button events out, LED patterns in.
#include "drivers/gpio/gpio_panel.h"

#include "drivers/gpio/file_gpio_lines.h"

#include <algorithm>
#include <cassert>
#include <chrono>

namespace fathom {

GpioPanel::GpioPanel(const GpioPanelConfig& config, std::unique_ptr<GpioLines> lines)
    : config_(config), lines_(std::move(lines)) {
  assert(lines_ != nullptr);
  assert(lines_->num_inputs() == static_cast<int>(config_.buttons.size()));
  DebounceOptions options;
  options.debounce_ns = config_.debounce_ms * 1'000'000;
  options.long_press_ns = config_.long_press_ms * 1'000'000;
  debouncers_.reserve(config_.buttons.size());
  for (int i = 0; i < lines_->num_inputs(); ++i) {
    debouncers_.emplace_back(options, i, lines_->ReadInput(i));
  }
}

GpioPanel::~GpioPanel() {
  Stop();
  if (lines_->num_outputs() > 0) lines_->SetOutput(0, false);
}

std::unique_ptr<GpioPanel> GpioPanel::Open(const GpioPanelConfig& config, std::string* error) {
  if (!ValidateGpioPanelConfig(config, error)) return nullptr;
  std::unique_ptr<GpioLines> lines = config.backend == "fake"
                                         ? OpenFileGpioLines(config, config.fake_dir, error)
                                         : OpenGpiodLines(config, error);
  if (lines == nullptr) return nullptr;
  return std::make_unique<GpioPanel>(config, std::move(lines));
}

void GpioPanel::Start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] {
    while (running_.load(std::memory_order_relaxed)) {
      if (!Step()) break;
    }
  });
}

void GpioPanel::Stop() {
  running_.store(false);
  if (thread_.joinable()) thread_.join();
}

bool GpioPanel::Step() {
  const int64_t now = lines_->NowNs();
  DriveLed(now);  // a pattern set since the last step shows before the wait
  int64_t deadline = now + kMaxWaitNs;
  for (const ButtonDebouncer& debouncer : debouncers_) {
    deadline = std::min(deadline, debouncer.NextDeadline());
  }
  {
    std::lock_guard lock(mutex_);
    deadline = std::min(deadline, led_.NextChangeNs(now));
  }
  const int n = lines_->WaitEdges(std::max(deadline, now), edges_);
  if (n < 0) {
    std::lock_guard lock(mutex_);
    counters_.failed = true;
    return false;
  }
  for (int i = 0; i < n; ++i) {
    const GpioEdge& edge = edges_[i];
    if (edge.input < 0 || edge.input >= num_buttons()) continue;
    {
      std::lock_guard lock(mutex_);
      ++counters_.edges;
    }
    for (const ButtonEvent& event : debouncers_[edge.input].Update(edge.t_ns, edge.active)) {
      Queue(event);
    }
  }
  const int64_t after = lines_->NowNs();
  for (ButtonDebouncer& debouncer : debouncers_) {
    for (const ButtonEvent& event : debouncer.Advance(after)) Queue(event);
  }
  DriveLed(after);
  return true;
}

void GpioPanel::Queue(const ButtonEvent& event) {
  {
    std::lock_guard lock(mutex_);
    ++counters_.events;
    if (queue_count_ == kQueueCapacity) {
      queue_head_ = (queue_head_ + 1) % kQueueCapacity;
      --queue_count_;
      ++counters_.events_dropped;
    }
    queue_[(queue_head_ + queue_count_) % kQueueCapacity] = event;
    ++queue_count_;
    if (config_.acknowledge && config_.led.line >= 0) {
      // The diver sees the press was taken: a short flicker for a click, a longer one for a
      // long press.
      if (event.type == ButtonEventType::kClick) led_.Flash(LedPattern::kFastBlink, 2, event.t_ns);
      if (event.type == ButtonEventType::kLongPress) {
        led_.Flash(LedPattern::kFastBlink, 5, event.t_ns);
      }
    }
  }
  event_ready_.notify_one();
}

void GpioPanel::DriveLed(int64_t now_ns) {
  if (lines_->num_outputs() == 0) return;
  bool on;
  {
    std::lock_guard lock(mutex_);
    on = led_.On(now_ns);
    if (led_known_ && on == led_on_) return;
    led_known_ = true;
    led_on_ = on;
  }
  lines_->SetOutput(0, on);
}

const std::string& GpioPanel::button_name(int index) const {
  static const std::string kNone;
  if (index < 0 || index >= static_cast<int>(config_.buttons.size())) return kNone;
  return config_.buttons[index].name;
}

int GpioPanel::FindButton(const std::string& name) const {
  for (size_t i = 0; i < config_.buttons.size(); ++i) {
    if (config_.buttons[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

bool GpioPanel::NextEvent(ButtonEvent* event) {
  std::lock_guard lock(mutex_);
  if (queue_count_ == 0) return false;
  *event = queue_[queue_head_];
  queue_head_ = (queue_head_ + 1) % kQueueCapacity;
  --queue_count_;
  return true;
}

bool GpioPanel::WaitEvent(int timeout_ms, ButtonEvent* event) {
  std::unique_lock lock(mutex_);
  if (!event_ready_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                             [this] { return queue_count_ > 0; })) {
    return false;
  }
  *event = queue_[queue_head_];
  queue_head_ = (queue_head_ + 1) % kQueueCapacity;
  --queue_count_;
  return true;
}

void GpioPanel::SetLedPattern(LedPattern pattern) {
  const int64_t now = lines_->NowNs();
  std::lock_guard lock(mutex_);
  led_.SetPattern(pattern, now);
}

void GpioPanel::FlashLed(LedPattern pattern, int cycles) {
  const int64_t now = lines_->NowNs();
  std::lock_guard lock(mutex_);
  led_.Flash(pattern, cycles, now);
}

LedPattern GpioPanel::led_pattern() const {
  std::lock_guard lock(mutex_);
  return led_.pattern();
}

GpioPanelCounters GpioPanel::Counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

}  // namespace fathom
