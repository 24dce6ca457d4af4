#include "tele/video/frame_exchange.hpp"

#include <cstring>

namespace tele::video {

FrameExchange::FrameExchange(int max_width, int max_height)
    : frames_{RgbFrame(max_width, max_height), RgbFrame(max_width, max_height),
              RgbFrame(max_width, max_height)} {}

// acq_rel on both exchanges: the producer's pixel writes happen before the consumer that takes
// the index reads them, and the consumer's reads of a frame it hands back happen before the
// producer writes into it again.
void FrameExchange::publish() noexcept {
  const uint32_t previous = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
  back_ = previous & ~kFresh;
  published_.fetch_add(1, std::memory_order_relaxed);
  if (previous & kFresh) superseded_.fetch_add(1, std::memory_order_relaxed);
}

bool FrameExchange::publishCopy(const RgbFrame& src) noexcept {
  RgbFrame& dst = back();
  if (!dst.setSize(src.width(), src.height())) return false;
  const size_t row_bytes = static_cast<size_t>(src.width()) * kRgbBytesPerPixel;
  for (int y = 0; y < src.height(); ++y) std::memcpy(dst.row(y), src.row(y), row_bytes);
  dst.setCaptureNs(src.captureNs());
  dst.setSequence(src.sequence());
  publish();
  return true;
}

const RgbFrame* FrameExchange::take() noexcept {
  if (!(middle_.load(std::memory_order_acquire) & kFresh)) return nullptr;
  const uint32_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
  front_ = previous & ~kFresh;
  taken_.fetch_add(1, std::memory_order_relaxed);
  return &frames_[front_];
}

}  // namespace tele::video
