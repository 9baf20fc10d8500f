// TimestampPairer: pairs free-running left/right camera buffers by their sensor timestamps.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

namespace fathom {

// Which camera of the rig a buffer came from.
enum class StereoSide : uint8_t { kLeft = 0, kRight = 1 };

// A buffer offered to (or given back by) the pairer: the camera's timestamp and an opaque id
// the backend uses to find its buffer again (a libcamera request index, a V4L2 buffer index).
struct StampedBuffer {
  StereoSide side = StereoSide::kLeft;
  int64_t t_ns = 0;
  uint32_t id = 0;
};

// Two buffers the pairer matched; `skew_ns` = right.t_ns - left.t_ns.
struct StampedPair {
  StampedBuffer left;
  StampedBuffer right;
  int64_t skew_ns = 0;
};

// Why the pairer gave a buffer back unpaired.
enum class DropReason : uint8_t {
  kUnmatched,   // the other camera has no frame within the tolerance of this one
  kOutOfOrder,  // the timestamp did not increase on this camera
  kOverflow,    // too many buffers pending on this camera (the other one stalled)
  kStale,       // pending longer than ReleaseOlderThan allowed
  kFlushed,     // released by Flush (stream stopping)
};

// Running totals since construction (or Reset).
struct PairerCounters {
  uint64_t pairs = 0;
  uint64_t unmatched[2] = {0, 0};  // per side
  uint64_t out_of_order = 0;
  uint64_t overflow = 0;
  uint64_t stale = 0;
  uint64_t flushed = 0;
};

// Pairs buffers from two cameras whose timestamps share one clock (libcamera's
// SensorTimestamp, V4L2's monotonic buffer timestamps). Each camera's buffers must arrive in
// timestamp order; the two cameras may interleave arbitrarily. A buffer pairs with the other
// camera's buffer closest in time within `tolerance_ns`; a buffer that can no longer find a
// partner is handed back at once so the backend can requeue it (cameras own few buffers).
//
// Because each camera's timestamps increase, a pending buffer older than (newest of the other
// camera - tolerance) can never pair and is dropped, so at most one camera has buffers pending
// at any time and the state is a small fixed ring: no heap allocation after construction.
// Choose `tolerance_ns` below half the frame period, or two frames of one camera could both
// fall within tolerance of one frame of the other (the closest wins, the other is dropped).
//
// Not thread-safe: feed it from the one capture thread.
class TimestampPairer {
 public:
  // Largest number of buffers held while waiting for the other camera.
  static constexpr int kMaxPending = 8;
  // Largest number of buffers one call can hand back.
  static constexpr int kMaxReleased = kMaxPending + 1;

  // What one call produced: at most one pair, and the buffers given back unpaired (with why).
  struct Result {
    std::optional<StampedPair> pair;
    std::array<StampedBuffer, kMaxReleased> released{};
    std::array<DropReason, kMaxReleased> reasons{};
    int num_released = 0;

    void Release(const StampedBuffer& buffer, DropReason reason);
  };

  // `max_pending` in [1, kMaxPending] (clamped): keep it below the camera's buffer count.
  explicit TimestampPairer(int64_t tolerance_ns, int max_pending = 2);

  // Offers a buffer from `buffer.side`. Every buffer offered comes back exactly once, either
  // in a pair or in `released`, from this call or a later one.
  Result Push(const StampedBuffer& buffer);
  // Gives back pending buffers with t_ns < `t_ns` (a camera stalled; call it with the other
  // camera's clock, e.g. now - a few frame periods).
  Result ReleaseOlderThan(int64_t t_ns);
  // Gives back every pending buffer (before stopping the cameras).
  Result Flush();
  // Forgets the last timestamps seen (after a restart, when clocks may jump back). Pending
  // buffers must have been flushed first.
  void ResetOrdering();

  int num_pending() const { return count_; }
  int64_t tolerance_ns() const { return tolerance_ns_; }
  const PairerCounters& counters() const { return counters_; }

 private:
  const StampedBuffer& Pending(int i) const { return ring_[(head_ + i) % kMaxPending]; }
  void PopFront() {
    head_ = (head_ + 1) % kMaxPending;
    --count_;
  }
  void PushBack(const StampedBuffer& buffer);
  void Drop(const StampedBuffer& buffer, DropReason reason, Result* result);

  int64_t tolerance_ns_;
  int max_pending_;
  std::array<StampedBuffer, kMaxPending> ring_{};
  int head_ = 0;
  int count_ = 0;  // all pending buffers are of one side: ring_[head_].side
  std::optional<int64_t> last_t_ns_[2];
  PairerCounters counters_;
};

// One word for a drop reason ("unmatched", "out-of-order", ...), for logs.
const char* DropReasonName(DropReason reason);

}  // namespace fathom
