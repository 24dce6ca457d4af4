// RGB frame buffers for the camera stream: 8-bit RGB interleaved (R, G, B per pixel), rows
// stride() bytes apart, storage allocated once for a maximum size so that changing the resolution
// or filling a frame never allocates.
//
//   tele::video::RgbFrame frame(1920, 1080);  // allocates 1920*1080*3 bytes, once
//   frame.setSize(1280, 720);                 // no allocation; false beyond the capacity
//   uint8_t* row = frame.row(10);             // 1280*3 bytes of row 10
//   frame.setCaptureNs(tele::nowNs());
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace tele::video {

inline constexpr int kRgbBytesPerPixel = 3;

class RgbFrame {
 public:
  // An empty frame with no capacity.
  RgbFrame() = default;
  // Allocates max_width x max_height pixels and sets the size to that maximum. Throws
  // tele::Error on a non-positive size.
  RgbFrame(int max_width, int max_height);

  // Sets the image size within the capacity (stride = width * 3); false and unchanged when it
  // does not fit or is not positive. Keeps the pixel bytes as they are. Real-time safe.
  [[nodiscard]] bool setSize(int width, int height) noexcept;
  [[nodiscard]] bool fits(int width, int height) const noexcept {
    return width > 0 && height > 0 && width <= max_width_ && height <= max_height_;
  }

  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  // Bytes from one row to the next.
  [[nodiscard]] int stride() const noexcept { return stride_; }
  [[nodiscard]] int maxWidth() const noexcept { return max_width_; }
  [[nodiscard]] int maxHeight() const noexcept { return max_height_; }
  // Bytes of the current image (stride * height).
  [[nodiscard]] size_t sizeBytes() const noexcept {
    return static_cast<size_t>(stride_) * static_cast<size_t>(height_);
  }
  [[nodiscard]] size_t capacityBytes() const noexcept { return storage_.size(); }

  [[nodiscard]] uint8_t* data() noexcept { return storage_.data(); }
  [[nodiscard]] const uint8_t* data() const noexcept { return storage_.data(); }
  [[nodiscard]] uint8_t* row(int y) noexcept {
    return storage_.data() + static_cast<size_t>(y) * static_cast<size_t>(stride_);
  }
  [[nodiscard]] const uint8_t* row(int y) const noexcept {
    return storage_.data() + static_cast<size_t>(y) * static_cast<size_t>(stride_);
  }
  // The current image's bytes.
  [[nodiscard]] std::span<uint8_t> bytes() noexcept { return {storage_.data(), sizeBytes()}; }
  [[nodiscard]] std::span<const uint8_t> bytes() const noexcept {
    return {storage_.data(), sizeBytes()};
  }

  // When the image was sensed (CLOCK_MONOTONIC ns of the process that captured it).
  [[nodiscard]] int64_t captureNs() const noexcept { return capture_ns_; }
  void setCaptureNs(int64_t t_ns) noexcept { capture_ns_ = t_ns; }
  // Frame counter of the source, for loss detection downstream.
  [[nodiscard]] uint64_t sequence() const noexcept { return sequence_; }
  void setSequence(uint64_t s) noexcept { sequence_ = s; }

 private:
  std::vector<uint8_t> storage_;
  int width_ = 0;
  int height_ = 0;
  int stride_ = 0;
  int max_width_ = 0;
  int max_height_ = 0;
  int64_t capture_ns_ = 0;
  uint64_t sequence_ = 0;
};

// Peak signal-to-noise ratio (dB) of b against a over their common size, all three channels;
// +infinity when identical, 0 when the sizes differ or are empty. For tests and benchmarks.
[[nodiscard]] double psnrDb(const RgbFrame& a, const RgbFrame& b) noexcept;

}  // namespace tele::video
