// A fixed set of preallocated RgbFrames handed out and returned by index, so a capture thread
// and an encoder (or sender) thread can pass frames between them without copying or allocating.
//
// Usage: one producer thread acquires a free frame, fills it and passes its index to one consumer
// thread (through a tele::SpscRing<int>, say); the consumer reads the frame and releases the
// index. acquire() and release() are lock-free and may run on different threads; acquire()
// makes the consumer's writes before release() visible to the producer (acquire/release
// ordering). Each index is owned by one thread at a time: only its holder touches the frame, and
// releases it once.
//
//   tele::video::FramePool pool(4, 1280, 720);
//   const int i = pool.acquire();               // producer; kNoFrame when all four are out
//   if (i != tele::video::FramePool::kNoFrame) {
//     RgbFrame& f = pool.frame(i);              // fill it (camera capture), then
//     ring.tryPush(i);                          // hand the index over
//   }
//   int k; if (ring.tryPop(k)) { encoder.encode(pool.frame(k)); pool.release(k); }  // consumer
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>

#include "tele/video/frame.hpp"

namespace tele::video {

class FramePool {
 public:
  static constexpr int kNoFrame = -1;

  // Allocates `count` frames of max_width x max_height. Throws tele::Error on a bad count or
  // size.
  FramePool(int count, int max_width, int max_height);
  FramePool(const FramePool&) = delete;
  FramePool& operator=(const FramePool&) = delete;

  // A free frame's index, now owned by the caller, or kNoFrame when every frame is out. Free
  // frames are handed out round-robin, so a released frame is reused last. Real-time safe.
  [[nodiscard]] int acquire() noexcept;
  // Returns a frame acquired earlier; false (and nothing changes) for an index out of range or
  // not out. Real-time safe.
  bool release(int index) noexcept;

  // The frame at `index` (0 <= index < size()); only its current holder may touch it.
  [[nodiscard]] RgbFrame& frame(int index) noexcept { return frames_[static_cast<size_t>(index)]; }
  [[nodiscard]] const RgbFrame& frame(int index) const noexcept {
    return frames_[static_cast<size_t>(index)];
  }
  [[nodiscard]] int size() const noexcept { return count_; }
  // Frames free right now (a snapshot when other threads are acquiring or releasing).
  [[nodiscard]] int available() const noexcept;

 private:
  int count_ = 0;
  std::unique_ptr<RgbFrame[]> frames_;
  std::unique_ptr<std::atomic<bool>[]> in_use_;
  std::atomic<uint32_t> next_{0};  // where the next acquire starts its scan
};

}  // namespace tele::video
