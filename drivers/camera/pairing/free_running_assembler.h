// FreeRunningAssembler: turns two free-running cameras' buffers into StereoFrames (pairing,
// copy into a pool, settings bookkeeping, a bounded queue) for the libcamera and V4L2 backends.
#pragma once

#include "drivers/camera/buffer_pool.h"
#include "drivers/camera/capture_stats.h"
#include "drivers/camera/pairing/timestamp_pairer.h"
#include "slam/base/stereo_frame.h"

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>

namespace fathom {

// How a camera buffer's bytes become the delivered image.
enum class SourceLayout : uint8_t {
  kCopy,        // same layout as the output format, rows `stride` bytes apart
  kYuyvToBgr,   // packed YUYV 4:2:2 (UVC webcams) → Bgr8
  kYuyvToMono,  // packed YUYV 4:2:2 → Mono8 (the Y plane)
};

// A camera buffer lent to the assembler. `data` stays valid until the assembler hands the id
// back (TimestampPairer semantics: every id comes back exactly once).
struct CameraBufferView {
  StereoSide side = StereoSide::kLeft;
  uint32_t id = 0;   // < kMaxBufferIds
  int64_t t_ns = 0;  // sensor timestamp (exposure start), host monotonic clock
  const uint8_t* data = nullptr;
  int stride = 0;
  // The settings this frame was exposed with, from the camera's metadata; < 0 = unknown (the
  // assembler then drops `settle_pairs` pairs after each settings change instead).
  double exposure_us = -1.0;
  double gain_db = -1.0;
  bool complete = true;  // false: the driver flagged the buffer as corrupt/short
};

// Capture-thread side: OnBuffer for each dequeued buffer, then give back the ids in
// `released` to the camera. Consumer side: NextPair. No heap allocation per frame: the pools,
// the queue and the pending table are sized in the constructor.
class FreeRunningAssembler {
 public:
  static constexpr int kMaxBufferIds = 64;
  static constexpr int kQueueCapacity = 4;

  struct Options {
    int width = 0;
    int height = 0;
    PixelFormat format = PixelFormat::kMono8;  // of the delivered images
    SourceLayout layout = SourceLayout::kCopy;
    int64_t tolerance_ns = 5'000'000;
    int max_pending = 2;
    int pool_buffers = 8;  // per camera
    int settle_pairs = 2;  // pairs dropped after a settings change when metadata is unknown
  };

  // Ids to give back to the camera after one OnBuffer (at most both of a pair plus what the
  // pairer released).
  struct Released {
    std::array<StampedBuffer, TimestampPairer::kMaxReleased + 2> buffers{};
    int count = 0;
    void Add(const StampedBuffer& b) { buffers[count++] = b; }
  };

  FreeRunningAssembler(const Options& options, CaptureStats* stats);

  // Capture thread. `now_ns` is the host monotonic time (for counters and stale release).
  void OnBuffer(const CameraBufferView& buffer, int64_t now_ns, Released* released);
  // Capture thread: gives back pending buffers older than `t_ns` (a camera stalled).
  void ReleaseOlderThan(int64_t t_ns, Released* released);
  // Capture thread, before stopping: gives back everything pending; the queue is emptied.
  void Flush(Released* released);
  // Capture thread: the settings both cameras were just told to use (applied from the next
  // frames on). Pairs are tagged with them; without metadata the next settle_pairs are dropped.
  void SettingsApplied(double exposure_us, double gain_db);

  // Consumer: the next pair (oldest first), waiting up to `timeout`. False on timeout or after
  // Close.
  bool NextPair(std::chrono::milliseconds timeout, StereoFrame* frame);
  // Wakes NextPair callers and makes them return false until Reopen.
  void Close();
  void Reopen();

  const PairerCounters& pairer_counters() const { return pairer_.counters(); }
  uint64_t settings_mismatch() const { return settings_mismatch_; }

 private:
  bool Convert(const CameraBufferView& view, BufferPool* pool, Image* image);
  void Deliver(StereoFrame&& frame);

  Options options_;
  CaptureStats* stats_;
  TimestampPairer pairer_;
  std::array<std::array<CameraBufferView, kMaxBufferIds>, 2> pending_{};
  std::array<BufferPool, 2> pools_;
  uint64_t sequence_ = 0;
  double exposure_us_ = 0.0;
  double gain_db_ = 0.0;
  int settle_left_ = 0;
  uint64_t settings_mismatch_ = 0;

  std::mutex mutex_;  // guards the queue
  std::condition_variable ready_;
  std::array<StereoFrame, kQueueCapacity> queue_{};
  int head_ = 0;
  int count_ = 0;
  bool closed_ = false;
};

}  // namespace fathom
