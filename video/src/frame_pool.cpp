#include "tele/video/frame_pool.hpp"

#include <string>

#include "tele/core/error.hpp"

namespace tele::video {

FramePool::FramePool(int count, int max_width, int max_height) {
  constexpr int kMaxFrames = 1024;
  if (count <= 0 || count > kMaxFrames) {
    throw Error("FramePool: bad frame count " + std::to_string(count));
  }
  frames_ = std::make_unique<RgbFrame[]>(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) frames_[static_cast<size_t>(i)] = RgbFrame(max_width, max_height);
  in_use_ = std::make_unique<std::atomic<bool>[]>(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) in_use_[static_cast<size_t>(i)].store(false);
  count_ = count;
}

// Real-time safe: one scan over the flags, no allocation, no lock.
int FramePool::acquire() noexcept {
  const uint32_t start = next_.load(std::memory_order_relaxed);
  for (int k = 0; k < count_; ++k) {
    const int i =
        static_cast<int>((start + static_cast<uint32_t>(k)) % static_cast<uint32_t>(count_));
    std::atomic<bool>& flag = in_use_[static_cast<size_t>(i)];
    bool expected = false;
    if (!flag.load(std::memory_order_relaxed)) {
      if (flag.compare_exchange_strong(expected, true, std::memory_order_acquire,
                                       std::memory_order_relaxed)) {
        next_.store(static_cast<uint32_t>(i + 1) % static_cast<uint32_t>(count_),
                    std::memory_order_relaxed);
        return i;
      }
    }
  }
  return kNoFrame;
}

// Real-time safe.
bool FramePool::release(int index) noexcept {
  if (index < 0 || index >= count_) return false;
  bool expected = true;
  return in_use_[static_cast<size_t>(index)].compare_exchange_strong(
      expected, false, std::memory_order_release, std::memory_order_relaxed);
}

int FramePool::available() const noexcept {
  int n = 0;
  for (int i = 0; i < count_; ++i) {
    if (!in_use_[static_cast<size_t>(i)].load(std::memory_order_relaxed)) ++n;
  }
  return n;
}

}  // namespace tele::video
