// The newest frame from one producer thread to one consumer thread, lock-free: a triple buffer
// of preallocated RgbFrames. The producer fills its back frame and publishes it; the consumer
// takes the newest published frame, which stays its own, unchanged, until it takes another.
// Neither side ever waits. A published frame the consumer never took (a newer one replaced it)
// is counted as superseded.
//
// The master's render stage publishes each new camera frame here for the operator's window,
// which shows whatever is newest when it draws.
//
//   tele::video::FrameExchange x(1280, 720);
//   // producer:
//   x.back().setSize(w, h); fill(x.back()); x.publish();
//   // consumer:
//   if (const tele::video::RgbFrame* f = x.take()) show(*f);
#pragma once

#include <array>
#include <atomic>
#include <cstdint>

#include "tele/video/frame.hpp"

namespace tele::video {

class FrameExchange {
 public:
  // No frames: enabled() is false and back() must not be used.
  FrameExchange() = default;
  // Allocates three max_width x max_height frames. Throws tele::Error on a bad size.
  FrameExchange(int max_width, int max_height);

  [[nodiscard]] bool enabled() const noexcept { return frames_[0].maxWidth() > 0; }

  // ---- producer (one thread) ----
  // The frame being filled; the producer's own until publish(). Real-time safe.
  [[nodiscard]] RgbFrame& back() noexcept { return frames_[back_]; }
  // Makes the back frame the newest and takes a fresh back frame. Real-time safe.
  void publish() noexcept;
  // Copies `src` (size, pixels, capture time, sequence) into the back frame and publishes it;
  // false (nothing published) when it does not fit. Real-time safe.
  bool publishCopy(const RgbFrame& src) noexcept;

  // ---- consumer (one thread) ----
  // The newest published frame if one arrived since the last take(), else nullptr. The frame
  // returned stays valid and unchanged until the next take(). Real-time safe.
  [[nodiscard]] const RgbFrame* take() noexcept;

  // Counters; any thread.
  [[nodiscard]] uint64_t published() const noexcept { return published_.load(); }
  [[nodiscard]] uint64_t taken() const noexcept { return taken_.load(); }
  [[nodiscard]] uint64_t superseded() const noexcept { return superseded_.load(); }

 private:
  static constexpr uint32_t kFresh = 4;  // flag in middle_: published and not yet taken

  std::array<RgbFrame, 3> frames_;
  uint32_t back_ = 0;                   // producer's
  uint32_t front_ = 2;                  // consumer's
  std::atomic<uint32_t> middle_{1};     // index | kFresh
  std::atomic<uint64_t> published_{0};  // written by the producer
  std::atomic<uint64_t> superseded_{0};
  std::atomic<uint64_t> taken_{0};  // written by the consumer
};

}  // namespace tele::video
