// ReplayStereoSource: a StereoSource that plays a recorded dataset (EuRoC/ASL, KITTI odometry).
#pragma once

#include "drivers/camera/buffer_pool.h"
#include "drivers/camera/replay/dataset_reader.h"
#include "drivers/camera/stereo_source.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <vector>

namespace fathom {

// Plays options.replay_path pair by pair, as fast as the consumer takes them or, with
// options.replay_realtime, at the recorded rate (frame i is due at Start + t_i − t_0). Pairs
// are decoded straight into buffer pools (options.buffers_per_camera per camera), so a replay
// does no per-frame allocation once running; when the consumer holds every buffer, NextPair
// waits for one (up to its timeout) instead of dropping, since a replay has no deadline.
// A listed pair that cannot be read is skipped with a warning and counted as missing.
// StereoFrame::sequence is the pair's index in the dataset; trigger_time_ns and both
// exposure_start_ns are the dataset's timestamps. Threads as in StereoSource.
class ReplayStereoSource : public StereoSource {
 public:
  CaptureStatus Open(const StereoSourceOptions& options) override;
  CaptureStatus Start() override;
  void Stop() override;
  CaptureStatus NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) override;
  void SetExposure(double exposure_us) override { exposure_us_.store(exposure_us); }
  void SetGain(double gain_db) override { gain_db_.store(gain_db); }
  std::array<CameraInfo, 2> cameras() const override;
  CaptureCounters Counters() const override;
  std::string_view backend() const override { return "replay"; }

  // The dataset being played, with its calibration; valid after a successful Open.
  const DatasetReader& dataset() const { return dataset_; }

 private:
  using Clock = std::chrono::steady_clock;

  DatasetReader dataset_;
  StereoSourceOptions options_;
  BufferPool pools_[2];
  DatasetReader::ImageScratch scratch_;
  std::atomic<double> exposure_us_{0.0};
  std::atomic<double> gain_db_{0.0};
  bool opened_ = false;
  std::atomic<bool> running_{false};
  size_t next_ = 0;
  Clock::time_point start_;

  mutable std::mutex mutex_;  // guards what other threads read: counters_, cameras_
  CaptureCounters counters_;
  std::array<CameraInfo, 2> cameras_;
  Clock::time_point first_pair_;
};

}  // namespace fathom
