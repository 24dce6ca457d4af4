// Splits one encoded video frame (JPEG) into kVideoFragment datagrams that fit under the MTU.
//
// The slave's camera path encodes a frame, then sends it as fragmentCount() datagrams on the
// video socket. Fragment i carries bytes [i * fragmentDataSize(), ...) of the frame: every
// fragment but the last carries exactly fragmentDataSize() bytes, the last one the rest (at least
// one byte; an empty frame is one fragment with no bytes). FrameReassembler (frame_reassembly.hpp)
// relies on, and checks, this layout. The fragmenter only views the frame: the frame's bytes must
// outlive it. It never allocates.
//
//   tele::net::VideoFragmenter frag(jpeg, {frame_id, capture_ns, 640, 480, 80});
//   std::array<uint8_t, tele::net::kMaxDatagram> buf;
//   for (size_t i = 0; i < frag.fragmentCount(); ++i) {
//     const tele::net::Header h{tele::net::MsgType::kVideoFragment, ++seq, now_ns};
//     video_channel.sendTo({buf.data(), frag.encodeFragment(i, h, buf)}, master);   // RT-safe
//   }
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "tele/net/wire.hpp"

namespace tele::net {

// What every fragment of a frame repeats about it.
struct VideoFrameInfo {
  uint32_t frame_id = 0;   // increasing by one per frame sent, per sender
  int64_t capture_ns = 0;  // slave clock, when the frame was captured
  uint16_t width = 0;      // px, > 0
  uint16_t height = 0;     // px, > 0
  uint8_t quality = 0;     // encoder quality setting
  VideoCodec codec = VideoCodec::kJpeg;
};

class VideoFragmenter {
 public:
  // Smallest max_datagram accepted: header, fixed fragment part and one byte of data.
  static constexpr size_t kMinDatagram = kHeaderSize + kVideoFragmentFixedSize + 1;

  // Views `frame`. max_datagram is clamped to kMaxDatagram. The fragmenter is invalid (valid()
  // false, no fragments) when the frame is larger than kMaxFrameBytes, width or height is 0,
  // max_datagram < kMinDatagram, or the frame would need more than 65535 fragments.
  // Real-time safe.
  VideoFragmenter(std::span<const uint8_t> frame, const VideoFrameInfo& info,
                  size_t max_datagram = kMaxDatagram) noexcept;

  [[nodiscard]] bool valid() const noexcept { return count_ > 0; }
  // Number of datagrams for the frame: 0 when invalid, else >= 1.
  [[nodiscard]] size_t fragmentCount() const noexcept { return count_; }
  // Data bytes in every fragment but the last (the stride of the offsets).
  [[nodiscard]] size_t fragmentDataSize() const noexcept { return stride_; }
  // Size of the largest datagram encodeFragment() writes.
  [[nodiscard]] size_t maxDatagramSize() const noexcept;
  // The message of fragment i (its data viewing the frame); i < fragmentCount().
  [[nodiscard]] VideoFragmentMsg fragment(size_t i) const noexcept;

  // Encodes fragment i into `out` with header h (h.type is not used); returns the datagram size,
  // or 0 when i >= fragmentCount() or `out` is too small. Real-time safe.
  size_t encodeFragment(size_t i, const Header& h, std::span<uint8_t> out) const noexcept;

 private:
  std::span<const uint8_t> frame_;
  VideoFrameInfo info_;
  size_t stride_ = 0;
  size_t count_ = 0;
};

}  // namespace tele::net
