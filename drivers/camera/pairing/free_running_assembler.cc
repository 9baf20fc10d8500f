// FreeRunningAssembler: turns two free-running cameras' buffers into StereoFrames.
#include "drivers/camera/pairing/free_running_assembler.h"

#include <opencv2/imgproc.hpp>

#include <cassert>
#include <cmath>
#include <cstring>

namespace fathom {
namespace {

bool SameSettings(double a, double b, double tolerance) { return std::abs(a - b) <= tolerance; }

}  // namespace

FreeRunningAssembler::FreeRunningAssembler(const Options& options, CaptureStats* stats)
    : options_(options),
      stats_(stats),
      pairer_(options.tolerance_ns, options.max_pending),
      pools_{BufferPool(options.pool_buffers, static_cast<size_t>(options.width) * options.height *
                                                  BytesPerPixel(options.format)),
             BufferPool(options.pool_buffers, static_cast<size_t>(options.width) * options.height *
                                                  BytesPerPixel(options.format))} {}

void FreeRunningAssembler::SettingsApplied(double exposure_us, double gain_db) {
  exposure_us_ = exposure_us;
  gain_db_ = gain_db;
  settle_left_ = options_.settle_pairs;
}

bool FreeRunningAssembler::Convert(const CameraBufferView& view, BufferPool* pool, Image* image) {
  const int index = pool->FindFree();
  if (index < 0) return false;
  const int w = options_.width;
  const int h = options_.height;
  uint8_t* dst = pool->data(index);
  const int dst_stride = w * BytesPerPixel(options_.format);
  switch (options_.layout) {
    case SourceLayout::kCopy:
      for (int y = 0; y < h; ++y) {
        std::memcpy(dst + static_cast<size_t>(y) * dst_stride,
                    view.data + static_cast<size_t>(y) * view.stride, dst_stride);
      }
      break;
    case SourceLayout::kYuyvToBgr:
    case SourceLayout::kYuyvToMono: {
      const cv::Mat src(h, w, CV_8UC2, const_cast<uint8_t*>(view.data), view.stride);
      cv::Mat out(h, w, options_.layout == SourceLayout::kYuyvToBgr ? CV_8UC3 : CV_8UC1, dst,
                  dst_stride);
      cv::cvtColor(src, out,
                   options_.layout == SourceLayout::kYuyvToBgr ? cv::COLOR_YUV2BGR_YUYV
                                                               : cv::COLOR_YUV2GRAY_YUYV);
      assert(out.data == dst);  // wrote in place, no reallocation
      break;
    }
  }
  *image = pool->Wrap(index, w, h, options_.format);
  return true;
}

void FreeRunningAssembler::OnBuffer(const CameraBufferView& buffer, int64_t now_ns,
                                    Released* released) {
  released->count = 0;
  if (buffer.id >= kMaxBufferIds) {
    released->Add({buffer.side, buffer.t_ns, buffer.id});
    stats_->AddDropped();
    return;
  }
  const int side = static_cast<int>(buffer.side);
  pending_[side][buffer.id] = buffer;
  const TimestampPairer::Result result = pairer_.Push({buffer.side, buffer.t_ns, buffer.id});
  for (int i = 0; i < result.num_released; ++i) {
    released->Add(result.released[i]);
    // A left frame that found no partner is a pair that did not happen.
    if (result.released[i].side == StereoSide::kLeft) {
      stats_->AddTrigger(0.0);
      stats_->AddMissing();
    }
  }
  if (!result.pair) return;
  const StampedPair& pair = *result.pair;
  released->Add(pair.left);
  released->Add(pair.right);
  const CameraBufferView& left = pending_[0][pair.left.id];
  const CameraBufferView& right = pending_[1][pair.right.id];
  stats_->AddTrigger(std::abs(static_cast<double>(pair.skew_ns)) / 1000.0);
  if (!left.complete || !right.complete) {
    stats_->AddIncomplete();
    return;
  }
  StereoFrame frame;
  if (left.exposure_us >= 0.0 && right.exposure_us >= 0.0) {
    // Metadata says what each frame used: a pair that straddles a change is dropped.
    if (!SameSettings(left.exposure_us, right.exposure_us, 0.01 * left.exposure_us + 1.0) ||
        !SameSettings(left.gain_db, right.gain_db, 0.1)) {
      ++settings_mismatch_;
      stats_->AddDropped();
      return;
    }
    frame.exposure_us = left.exposure_us;
    frame.gain_db = left.gain_db;
  } else {
    if (settle_left_ > 0) {
      --settle_left_;
      stats_->AddDropped();
      return;
    }
    frame.exposure_us = exposure_us_;
    frame.gain_db = gain_db_;
  }
  if (!Convert(left, &pools_[0], &frame.left) || !Convert(right, &pools_[1], &frame.right)) {
    // The consumer holds every pool buffer.
    frame = StereoFrame();
    stats_->AddQueueFull();
    return;
  }
  frame.sequence = ++sequence_;
  frame.trigger_time_ns = std::min(left.t_ns, right.t_ns);
  frame.exposure_start_ns[0] = left.t_ns;
  frame.exposure_start_ns[1] = right.t_ns;
  stats_->AddPair(now_ns);
  Deliver(std::move(frame));
}

void FreeRunningAssembler::Deliver(StereoFrame&& frame) {
  StereoFrame evicted;  // dropped outside the lock
  {
    std::lock_guard lock(mutex_);
    if (count_ == kQueueCapacity) {
      evicted = std::move(queue_[head_]);
      head_ = (head_ + 1) % kQueueCapacity;
      --count_;
      stats_->AddQueueFull();
    }
    queue_[(head_ + count_) % kQueueCapacity] = std::move(frame);
    ++count_;
  }
  ready_.notify_one();
}

void FreeRunningAssembler::ReleaseOlderThan(int64_t t_ns, Released* released) {
  released->count = 0;
  const TimestampPairer::Result result = pairer_.ReleaseOlderThan(t_ns);
  for (int i = 0; i < result.num_released; ++i) {
    released->Add(result.released[i]);
    if (result.released[i].side == StereoSide::kLeft) {
      stats_->AddTrigger(0.0);
      stats_->AddMissing();
    }
  }
}

void FreeRunningAssembler::Flush(Released* released) {
  released->count = 0;
  const TimestampPairer::Result result = pairer_.Flush();
  for (int i = 0; i < result.num_released; ++i) released->Add(result.released[i]);
  pairer_.ResetOrdering();
  std::lock_guard lock(mutex_);
  for (StereoFrame& frame : queue_) frame = StereoFrame();
  head_ = 0;
  count_ = 0;
}

bool FreeRunningAssembler::NextPair(std::chrono::milliseconds timeout, StereoFrame* frame) {
  std::unique_lock lock(mutex_);
  if (!ready_.wait_for(lock, timeout, [this] { return count_ > 0 || closed_; })) return false;
  if (count_ == 0) return false;
  *frame = std::move(queue_[head_]);
  queue_[head_] = StereoFrame();
  head_ = (head_ + 1) % kQueueCapacity;
  --count_;
  return true;
}

void FreeRunningAssembler::Close() {
  {
    std::lock_guard lock(mutex_);
    closed_ = true;
  }
  ready_.notify_all();
}

void FreeRunningAssembler::Reopen() {
  std::lock_guard lock(mutex_);
  closed_ = false;
}

}  // namespace fathom
