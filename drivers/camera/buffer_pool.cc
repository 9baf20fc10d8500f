// BufferPool: buffers allocated once, lent through pre-made shared_ptrs.
#include "drivers/camera/buffer_pool.h"

#include <atomic>
#include <cassert>

namespace fathom {

BufferPool::BufferPool(int count, size_t buffer_bytes) : buffer_bytes_(buffer_bytes) {
  slots_.reserve(count);
  for (int i = 0; i < count; ++i) {
    auto slot = std::make_shared<Slot>();
    slot->bytes = std::make_unique<uint8_t[]>(buffer_bytes);
    slots_.push_back(std::move(slot));
  }
}

uint8_t* BufferPool::data(int index) const { return slots_[index]->bytes.get(); }

bool BufferPool::IsFree(int index) const {
  // Only this thread makes new references, so use_count()==1 is stable once seen. The fence
  // pairs with the release decrement of the consumer's last shared_ptr, so its reads of the
  // pixels happen before the producer writes the buffer again.
  const bool free = slots_[index].use_count() == 1;
  std::atomic_thread_fence(std::memory_order_acquire);
  return free;
}

int BufferPool::FindFree() {
  const int n = count();
  for (int k = 0; k < n; ++k) {
    const int index = (next_ + k) % n;
    if (IsFree(index)) {
      next_ = (index + 1) % n;
      return index;
    }
  }
  return -1;
}

int BufferPool::FreeCount() const {
  int free = 0;
  for (int i = 0; i < count(); ++i) free += IsFree(i) ? 1 : 0;
  return free;
}

Image BufferPool::Wrap(int index, int width, int height, PixelFormat format, int stride) const {
  if (stride == 0) stride = width * BytesPerPixel(format);
  assert(static_cast<size_t>(stride) * height <= buffer_bytes_);
  const std::shared_ptr<Slot>& slot = slots_[index];
  return Image::Wrap(slot->bytes.get(), width, height, stride, format,
                     std::shared_ptr<const void>(slot));
}

}  // namespace fathom
