// Fuzz target: video reassembly (net::FrameReassembler, net/frame_reassembly.hpp) over a sequence
// of fragments and calls.
//
// Input layout (fields little-endian; a short input reads zeros, see fuzz_support.hpp):
//   4 bytes   configuration: slots = 1 + b0 % 8, max frame bytes = 1 + (b1 | b2 << 8) % 16384,
//             timeout = (1 + b3) ms
//   records, to the end of the input, each an op byte then its operands:
//     op % 4 == 0  u16 length n, then n bytes: a datagram, through net::decode(); a decoded
//                  kVideoFragment goes to add()
//     op % 4 == 1  u16 length n, then n bytes: a datagram whose fragment fields are taken as they
//                  are, without the decoder's checks (add() must check them itself)
//     op % 4 == 2  release()
//     op % 4 == 3  expire() when bit 2 is clear, else reset()
//   before each record the receiver's clock advances by op >> 3 ms (0..31 ms).
// Seeds are made from VideoFragmenter's datagrams (make_seeds.cpp).
//
// Checks beyond the sanitizers: a completed frame holds exactly the bytes of the fragments that
// were stored for it (a shadow copy of every accepted fragment), is frame_bytes long and within
// the configured size; the drop counters add up; no more frames pend than there are slots.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <map>
#include <optional>
#include <span>
#include <utility>
#include <variant>
#include <vector>

#include "fuzz_support.hpp"
#include "tele/net/frame_reassembly.hpp"
#include "tele/net/wire.hpp"

using namespace tele::net;
using Result = FrameReassembler::Result;

namespace {

constexpr int64_t kMs = 1'000'000;

// The fragment fields of a datagram taken as they are: only the sizes are checked, no values.
std::optional<VideoFragmentMsg> rawFragment(std::span<const uint8_t> datagram) {
  if (datagram.size() < kHeaderSize + kVideoFragmentFixedSize) return std::nullopt;
  tele::fuzz::ByteReader r(datagram.subspan(kHeaderSize));
  VideoFragmentMsg f;
  f.frame_id = r.take<uint32_t>();
  f.fragment_index = r.take<uint16_t>();
  f.fragment_count = r.take<uint16_t>();
  f.capture_ns = static_cast<int64_t>(r.take<uint64_t>());
  f.frame_bytes = r.take<uint32_t>();
  f.offset = r.take<uint32_t>();
  f.width = r.take<uint16_t>();
  f.height = r.take<uint16_t>();
  f.codec = static_cast<VideoCodec>(r.take<uint8_t>());
  f.quality = r.take<uint8_t>();
  f.data = datagram.subspan(kHeaderSize + kVideoFragmentFixedSize);
  return f;
}

// What the harness saw stored, per frame id and fragment index: offset and bytes.
using Shadow = std::map<std::pair<uint32_t, uint16_t>, std::pair<uint32_t, std::vector<uint8_t>>>;

// A completed frame must be the stored fragments of its frame, each at its offset.
void checkCompleted(const CompletedFrame& c, const VideoFragmentMsg& last, size_t max_bytes,
                    Shadow& shadow) {
  TELE_FUZZ_CHECK(c.frame_id == last.frame_id);
  TELE_FUZZ_CHECK(c.bytes.size() == last.frame_bytes);
  TELE_FUZZ_CHECK(c.bytes.size() <= max_bytes);
  size_t covered = 0;
  for (uint16_t i = 0; i < last.fragment_count; ++i) {
    const auto it = shadow.find({c.frame_id, i});
    TELE_FUZZ_CHECK(it != shadow.end());
    const auto& [offset, bytes] = it->second;
    TELE_FUZZ_CHECK(offset + bytes.size() <= c.bytes.size());
    TELE_FUZZ_CHECK(bytes.empty() ||
                    std::memcmp(c.bytes.data() + offset, bytes.data(), bytes.size()) == 0);
    covered += bytes.size();
  }
  TELE_FUZZ_CHECK(covered == c.bytes.size());
  // The frame's id may come again later as a new frame (a restarted sender).
  shadow.erase(shadow.lower_bound({c.frame_id, 0}), shadow.upper_bound({c.frame_id, 0xFFFF}));
}

void checkCounters(const FrameReassembler& r, uint64_t adds) {
  const ReassemblyCounters& k = r.counters();
  TELE_FUZZ_CHECK(k.fragments_received == adds);
  TELE_FUZZ_CHECK(k.frames_dropped == k.frames_evicted + k.frames_expired + k.frames_superseded);
  TELE_FUZZ_CHECK(r.pendingFrames() <= r.slotCount());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tele::fuzz::ByteReader in({data, size});
  const size_t slots = 1 + in.take<uint8_t>() % 8;
  const size_t max_bytes = 1 + in.take<uint16_t>() % 16384;
  const int64_t timeout_ns = (1 + int64_t{in.take<uint8_t>()}) * kMs;
  FrameReassembler reasm(slots, max_bytes, timeout_ns);

  Shadow shadow;
  int64_t now_ns = 1'000 * kMs;
  uint64_t adds = 0;
  while (!in.empty()) {
    const uint8_t op = in.take<uint8_t>();
    now_ns += (op >> 3) * kMs;
    switch (op % 4) {
      case 0:
      case 1: {
        const auto datagram = in.takeBytes(in.take<uint16_t>());
        std::optional<VideoFragmentMsg> f;
        if (op % 4 == 1) {
          f = rawFragment(datagram);
        } else if (Message m; decode(datagram, m) == DecodeError::kOk) {
          if (const auto* v = std::get_if<VideoFragmentMsg>(&m.payload)) f = *v;
        }
        if (!f) break;
        ++adds;
        const Result res = reasm.add(*f, now_ns);
        if (res == Result::kStored || res == Result::kCompleted) {
          shadow[{f->frame_id, f->fragment_index}] = {
              f->offset, std::vector<uint8_t>(f->data.begin(), f->data.end())};
        }
        if (res == Result::kCompleted) {
          TELE_FUZZ_CHECK(reasm.completed() != nullptr);
          checkCompleted(*reasm.completed(), *f, max_bytes, shadow);
        } else {
          TELE_FUZZ_CHECK(reasm.completed() == nullptr);
        }
        break;
      }
      case 2:
        reasm.release();
        TELE_FUZZ_CHECK(reasm.completed() == nullptr);
        break;
      default:
        if ((op & 4) == 0) {
          const bool had = reasm.completed() != nullptr;
          const size_t pending = reasm.pendingFrames();
          const size_t expired = reasm.expire(now_ns);
          TELE_FUZZ_CHECK(expired <= pending && reasm.pendingFrames() == pending - expired);
          TELE_FUZZ_CHECK((reasm.completed() != nullptr) == had);
        } else {
          reasm.reset();
          TELE_FUZZ_CHECK(reasm.completed() == nullptr && reasm.pendingFrames() == 0);
        }
        break;
    }
    checkCounters(reasm, adds);
  }
  return 0;
}
