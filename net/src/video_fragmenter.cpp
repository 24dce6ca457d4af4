#include "tele/net/video_fragmenter.hpp"

#include <algorithm>
#include <limits>

namespace tele::net {

VideoFragmenter::VideoFragmenter(std::span<const uint8_t> frame, const VideoFrameInfo& info,
                                 size_t max_datagram) noexcept
    : frame_(frame), info_(info) {
  max_datagram = std::min(max_datagram, kMaxDatagram);
  if (frame.size() > kMaxFrameBytes || info.width == 0 || info.height == 0 ||
      max_datagram < kMinDatagram) {
    return;
  }
  const size_t stride = max_datagram - kHeaderSize - kVideoFragmentFixedSize;
  const size_t count = frame.empty() ? 1 : (frame.size() + stride - 1) / stride;
  if (count > std::numeric_limits<uint16_t>::max()) return;
  stride_ = stride;
  count_ = count;
}

size_t VideoFragmenter::maxDatagramSize() const noexcept {
  if (count_ == 0) return 0;
  return kHeaderSize + kVideoFragmentFixedSize + std::min(stride_, frame_.size());
}

VideoFragmentMsg VideoFragmenter::fragment(size_t i) const noexcept {
  VideoFragmentMsg m;
  m.frame_id = info_.frame_id;
  m.fragment_index = static_cast<uint16_t>(i);
  m.fragment_count = static_cast<uint16_t>(count_);
  m.capture_ns = info_.capture_ns;
  m.frame_bytes = static_cast<uint32_t>(frame_.size());
  m.width = info_.width;
  m.height = info_.height;
  m.codec = info_.codec;
  m.quality = info_.quality;
  if (i >= count_) return m;
  const size_t offset = i * stride_;
  m.offset = static_cast<uint32_t>(offset);
  m.data = frame_.subspan(offset, std::min(stride_, frame_.size() - offset));
  return m;
}

size_t VideoFragmenter::encodeFragment(size_t i, const Header& h,
                                       std::span<uint8_t> out) const noexcept {
  if (i >= count_) return 0;
  return encode(h, fragment(i), out);
}

}  // namespace tele::net
