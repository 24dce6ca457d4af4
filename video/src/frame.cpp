#include "tele/video/frame.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "tele/core/error.hpp"

namespace tele::video {

RgbFrame::RgbFrame(int max_width, int max_height) {
  // 32767 x 32767 keeps every byte offset inside size_t and every row inside int.
  constexpr int kMaxSide = 32767;
  if (max_width <= 0 || max_height <= 0 || max_width > kMaxSide || max_height > kMaxSide) {
    throw Error("RgbFrame: bad maximum size " + std::to_string(max_width) + "x" +
                std::to_string(max_height));
  }
  storage_.resize(static_cast<size_t>(max_width) * static_cast<size_t>(max_height) *
                  static_cast<size_t>(kRgbBytesPerPixel));
  max_width_ = max_width;
  max_height_ = max_height;
  width_ = max_width;
  height_ = max_height;
  stride_ = max_width * kRgbBytesPerPixel;
}

// Real-time safe: bookkeeping only.
bool RgbFrame::setSize(int width, int height) noexcept {
  if (!fits(width, height)) return false;
  width_ = width;
  height_ = height;
  stride_ = width * kRgbBytesPerPixel;
  return true;
}

double psnrDb(const RgbFrame& a, const RgbFrame& b) noexcept {
  if (a.width() != b.width() || a.height() != b.height() || a.width() <= 0 || a.height() <= 0) {
    return 0.0;
  }
  uint64_t sse = 0;
  const int row_bytes = a.width() * kRgbBytesPerPixel;
  for (int y = 0; y < a.height(); ++y) {
    const uint8_t* pa = a.row(y);
    const uint8_t* pb = b.row(y);
    for (int i = 0; i < row_bytes; ++i) {
      const int d = static_cast<int>(pa[i]) - static_cast<int>(pb[i]);
      sse += static_cast<uint64_t>(d * d);
    }
  }
  if (sse == 0) return std::numeric_limits<double>::infinity();
  const double mse = static_cast<double>(sse) / (static_cast<double>(row_bytes) * a.height());
  return 10.0 * std::log10(255.0 * 255.0 / mse);
}

}  // namespace tele::video
