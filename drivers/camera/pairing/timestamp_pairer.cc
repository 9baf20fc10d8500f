// TimestampPairer: pairs free-running left/right camera buffers by their sensor timestamps.
#include "drivers/camera/pairing/timestamp_pairer.h"

#include <algorithm>
#include <cassert>
#include <cstdlib>

namespace fathom {
namespace {

int Index(StereoSide side) { return static_cast<int>(side); }

StereoSide Other(StereoSide side) {
  return side == StereoSide::kLeft ? StereoSide::kRight : StereoSide::kLeft;
}

int64_t AbsDiff(int64_t a, int64_t b) { return a > b ? a - b : b - a; }

}  // namespace

void TimestampPairer::Result::Release(const StampedBuffer& buffer, DropReason reason) {
  assert(num_released < kMaxReleased);
  released[num_released] = buffer;
  reasons[num_released] = reason;
  ++num_released;
}

TimestampPairer::TimestampPairer(int64_t tolerance_ns, int max_pending)
    : tolerance_ns_(std::max<int64_t>(0, tolerance_ns)),
      max_pending_(std::clamp(max_pending, 1, kMaxPending)) {}

void TimestampPairer::PushBack(const StampedBuffer& buffer) {
  assert(count_ < kMaxPending);
  ring_[(head_ + count_) % kMaxPending] = buffer;
  ++count_;
}

void TimestampPairer::Drop(const StampedBuffer& buffer, DropReason reason, Result* result) {
  switch (reason) {
    case DropReason::kUnmatched:
      ++counters_.unmatched[Index(buffer.side)];
      break;
    case DropReason::kOutOfOrder:
      ++counters_.out_of_order;
      break;
    case DropReason::kOverflow:
      ++counters_.overflow;
      break;
    case DropReason::kStale:
      ++counters_.stale;
      break;
    case DropReason::kFlushed:
      ++counters_.flushed;
      break;
  }
  result->Release(buffer, reason);
}

TimestampPairer::Result TimestampPairer::Push(const StampedBuffer& buffer) {
  Result result;
  const int side = Index(buffer.side);
  const int other = Index(Other(buffer.side));
  if (last_t_ns_[side].has_value() && buffer.t_ns <= *last_t_ns_[side]) {
    Drop(buffer, DropReason::kOutOfOrder, &result);
    return result;
  }
  last_t_ns_[side] = buffer.t_ns;

  if (count_ > 0 && Pending(0).side != buffer.side) {
    // The other camera is waiting. Its buffers too old for this one can never pair: every
    // later buffer of this camera is later still.
    while (count_ > 0 && Pending(0).t_ns < buffer.t_ns - tolerance_ns_) {
      Drop(Pending(0), DropReason::kUnmatched, &result);
      PopFront();
    }
    if (count_ > 0) {
      if (Pending(0).t_ns > buffer.t_ns + tolerance_ns_) {
        // Everything pending, and everything the other camera sends later, is too late.
        Drop(buffer, DropReason::kUnmatched, &result);
        return result;
      }
      int best = 0;
      while (best + 1 < count_ && Pending(best + 1).t_ns <= buffer.t_ns + tolerance_ns_ &&
             AbsDiff(Pending(best + 1).t_ns, buffer.t_ns) <
                 AbsDiff(Pending(best).t_ns, buffer.t_ns)) {
        ++best;
      }
      for (int i = 0; i < best; ++i) {
        Drop(Pending(0), DropReason::kUnmatched, &result);
        PopFront();
      }
      StampedPair pair;
      pair.left = buffer.side == StereoSide::kLeft ? buffer : Pending(0);
      pair.right = buffer.side == StereoSide::kLeft ? Pending(0) : buffer;
      pair.skew_ns = pair.right.t_ns - pair.left.t_ns;
      PopFront();
      ++counters_.pairs;
      result.pair = pair;
      return result;
    }
  }

  // Nothing of the other camera is pending. If the other camera has already moved past this
  // buffer by more than the tolerance, nothing it sends later can pair with it.
  if (count_ == 0 && last_t_ns_[other].has_value() &&
      buffer.t_ns + tolerance_ns_ < *last_t_ns_[other]) {
    Drop(buffer, DropReason::kUnmatched, &result);
    return result;
  }
  if (count_ == max_pending_) {
    Drop(Pending(0), DropReason::kOverflow, &result);
    PopFront();
  }
  PushBack(buffer);
  return result;
}

TimestampPairer::Result TimestampPairer::ReleaseOlderThan(int64_t t_ns) {
  Result result;
  while (count_ > 0 && Pending(0).t_ns < t_ns) {
    Drop(Pending(0), DropReason::kStale, &result);
    PopFront();
  }
  return result;
}

TimestampPairer::Result TimestampPairer::Flush() {
  Result result;
  while (count_ > 0) {
    Drop(Pending(0), DropReason::kFlushed, &result);
    PopFront();
  }
  return result;
}

void TimestampPairer::ResetOrdering() {
  last_t_ns_[0].reset();
  last_t_ns_[1].reset();
}

const char* DropReasonName(DropReason reason) {
  switch (reason) {
    case DropReason::kUnmatched:
      return "unmatched";
    case DropReason::kOutOfOrder:
      return "out-of-order";
    case DropReason::kOverflow:
      return "overflow";
    case DropReason::kStale:
      return "stale";
    case DropReason::kFlushed:
      return "flushed";
  }
  return "unknown";
}

}  // namespace fathom
