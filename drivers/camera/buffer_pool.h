// BufferPool: fixed camera buffers allocated once and lent to Images, so capture does no
// per-frame heap allocation.
#pragma once

#include "slam/base/image.h"

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace fathom {

// `count` buffers of `buffer_bytes` each, allocated in the constructor. A buffer is lent by
// Wrap(): the returned Image holds a pre-made shared_ptr to the buffer's slot (copying it does
// not allocate), and the buffer is free again once every copy of that Image has been dropped
// (in any thread). The memory lives as long as the last Image on it, even past the pool.
//
// Threads: FindFree/IsFree/Wrap/Acquire from the one producer (capture) thread; Images made by
// Wrap may be dropped from any thread.
class BufferPool {
 public:
  BufferPool() = default;
  BufferPool(int count, size_t buffer_bytes);

  int count() const { return static_cast<int>(slots_.size()); }
  size_t buffer_bytes() const { return buffer_bytes_; }
  uint8_t* data(int index) const;

  // True when no Image lent from buffer `index` is alive.
  bool IsFree(int index) const;
  // The index of a free buffer, or -1 when all are lent; round robin so buffers age evenly.
  int FindFree();
  // Number of buffers currently free.
  int FreeCount() const;
  // Lends buffer `index` as an image (the caller has filled it); it is busy until every copy
  // of the returned Image is gone. `stride` 0 means width × bytes per pixel.
  Image Wrap(int index, int width, int height, PixelFormat format, int stride = 0) const;

 private:
  struct Slot {
    std::unique_ptr<uint8_t[]> bytes;
  };
  std::vector<std::shared_ptr<Slot>> slots_;
  size_t buffer_bytes_ = 0;
  int next_ = 0;
};

}  // namespace fathom
