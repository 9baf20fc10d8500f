// ReplayStereoSource: a StereoSource that plays a recorded dataset (EuRoC/ASL, KITTI odometry).
#include "drivers/camera/replay/replay_source.h"

#include <spdlog/spdlog.h>

#include <thread>

namespace fathom {
namespace {

// How often NextPair looks for a buffer the consumer has released.
constexpr std::chrono::microseconds kBufferPollInterval{500};

}  // namespace

std::unique_ptr<StereoSource> NewReplayStereoSource() {
  return std::make_unique<ReplayStereoSource>();
}

CaptureStatus ReplayStereoSource::Open(const StereoSourceOptions& options) {
  Stop();
  opened_ = false;
  if (options.replay_path.empty()) {
    return CaptureStatus::Error(CaptureErrorCode::kError,
                                "cameras.replay.path: empty, expected a dataset folder to replay");
  }
  std::string error;
  if (!dataset_.Open(options.replay_path, &error)) {
    return CaptureStatus::Error(CaptureErrorCode::kError, "replay: " + error);
  }
  options_ = options;
  const int buffers = std::max(options.buffers_per_camera, 2);
  const size_t bytes = static_cast<size_t>(dataset_.width()) * dataset_.height() *
                       BytesPerPixel(dataset_.pixel_format());
  for (BufferPool& pool : pools_) pool = BufferPool(buffers, bytes);
  exposure_us_.store(options.exposure_us);
  gain_db_.store(options.gain_db);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    counters_ = CaptureCounters();
    counters_.missing = static_cast<uint64_t>(dataset_.skipped_missing());
    counters_.dropped = counters_.missing;
    counters_.triggers = counters_.missing;  // rows skipped at Open count as lost triggers
    for (int k = 0; k < 2; ++k) {
      CameraInfo& info = cameras_[k];
      info = CameraInfo();
      info.vendor = "dataset";
      info.model = std::string(DatasetFormatName(dataset_.format()));
      info.serial = k == 0 ? "cam0" : "cam1";
      info.address = dataset_.path();
      info.transport = "replay";
      info.width = dataset_.width();
      info.height = dataset_.height();
      info.pixel_format = dataset_.pixel_format();
      info.exposure_min_us = 0.0;
      info.exposure_max_us = 1e6;
      info.gain_max_db = 48.0;
    }
  }
  spdlog::info("replay: {} ({}), {} pairs of {}x{} {}", dataset_.path(),
               DatasetFormatName(dataset_.format()), dataset_.size(), dataset_.width(),
               dataset_.height(), PixelFormatName(dataset_.pixel_format()));
  opened_ = true;
  next_ = 0;
  return CaptureStatus::Ok();
}

CaptureStatus ReplayStereoSource::Start() {
  if (!opened_) {
    return CaptureStatus::Error(CaptureErrorCode::kError, "replay: Start before a successful Open");
  }
  // Frame next_ is due now; a restart after Stop continues where the replay stopped.
  const int64_t offset_ns =
      next_ < dataset_.size() ? dataset_.frames()[next_].time_ns - dataset_.frames()[0].time_ns : 0;
  start_ = Clock::now() - std::chrono::nanoseconds(offset_ns);
  running_ = true;
  return CaptureStatus::Ok();
}

void ReplayStereoSource::Stop() { running_ = false; }

CaptureStatus ReplayStereoSource::NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) {
  if (!running_) return CaptureStatus{CaptureErrorCode::kEndOfStream, {}};
  const Clock::time_point deadline = Clock::now() + timeout;
  auto timed_out = [&] {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.timeouts;
    return CaptureStatus{CaptureErrorCode::kTimeout, {}};
  };
  while (next_ < dataset_.size()) {
    const DatasetFrame& item = dataset_.frames()[next_];
    if (options_.replay_realtime) {
      const Clock::time_point due =
          start_ + std::chrono::nanoseconds(item.time_ns - dataset_.frames()[0].time_ns);
      if (due > deadline) {
        std::this_thread::sleep_until(deadline);
        return timed_out();
      }
      std::this_thread::sleep_until(due);
    }
    // Two free buffers; the consumer releases them by dropping frames.
    int slot[2] = {pools_[0].FindFree(), pools_[1].FindFree()};
    while (slot[0] < 0 || slot[1] < 0) {
      if (Clock::now() >= deadline) return timed_out();
      std::this_thread::sleep_for(kBufferPollInterval);
      if (slot[0] < 0) slot[0] = pools_[0].FindFree();
      if (slot[1] < 0) slot[1] = pools_[1].FindFree();
    }
    const int type = BytesPerPixel(dataset_.pixel_format()) == 1 ? CV_8UC1 : CV_8UC3;
    cv::Mat left(dataset_.height(), dataset_.width(), type, pools_[0].data(slot[0]));
    cv::Mat right(dataset_.height(), dataset_.width(), type, pools_[1].data(slot[1]));
    std::string error;
    const size_t index = next_++;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++counters_.triggers;
    }
    if (!dataset_.Read(index, &left, &right, &scratch_, &error)) {
      spdlog::warn("replay: {}; pair {} skipped", error, index);
      std::lock_guard<std::mutex> lock(mutex_);
      ++counters_.missing;
      ++counters_.dropped;
      continue;
    }
    frame->sequence = index;
    frame->trigger_time_ns = item.time_ns;
    frame->exposure_start_ns[0] = item.time_ns;
    frame->exposure_start_ns[1] = item.time_ns;
    frame->exposure_us = exposure_us_.load();
    frame->gain_db = gain_db_.load();
    frame->left =
        pools_[0].Wrap(slot[0], dataset_.width(), dataset_.height(), dataset_.pixel_format());
    frame->right =
        pools_[1].Wrap(slot[1], dataset_.width(), dataset_.height(), dataset_.pixel_format());
    std::lock_guard<std::mutex> lock(mutex_);
    const Clock::time_point now = Clock::now();
    if (counters_.pairs == 0) first_pair_ = now;
    ++counters_.pairs;
    counters_.elapsed_s = std::chrono::duration<double>(now - first_pair_).count();
    counters_.pairs_per_s =
        counters_.elapsed_s > 0.0 ? (counters_.pairs - 1) / counters_.elapsed_s : 0.0;
    return CaptureStatus::Ok();
  }
  running_ = false;
  return CaptureStatus{CaptureErrorCode::kEndOfStream, {}};
}

std::array<CameraInfo, 2> ReplayStereoSource::cameras() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return cameras_;
}

CaptureCounters ReplayStereoSource::Counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

}  // namespace fathom
