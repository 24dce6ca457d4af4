// Bounded reassembly of video frames from kVideoFragment datagrams, on the master's video socket.
//
// A fixed number of slots, each with a buffer of max_frame_bytes and a fragment bitmap, is
// allocated by the constructor; nothing is allocated afterwards. Each fragment's bytes are copied
// to their offset in the slot of their frame; when the last missing fragment arrives the frame is
// complete and exposed as a CompletedFrame view into its slot.
//
// Ownership of a completed frame: the view (and the slot under it) stays valid until the next
// call to add(), release() or reset(), whichever comes first. The next stage copies or decodes it
// at once, before handing the next datagram to add().
//
// Frames are delivered in frame-id order (serial-number order, so ids may wrap). A frame is never
// allowed to stall the stream:
//  - a frame older than the newest completed one is stale: its fragments are not stored
//    (frames_stale); an incomplete frame still in a slot when a newer frame completes is dropped
//    (frames_superseded);
//  - when every slot holds an incomplete frame and a fragment of another frame arrives, the
//    incomplete frame whose first fragment arrived earliest is dropped (frames_evicted);
//  - an incomplete frame whose first fragment arrived more than the timeout ago is dropped, on
//    add() and on expire() (frames_expired).
// frames_dropped = frames_evicted + frames_expired + frames_superseded. So a frame that lost a
// fragment is dropped and counted once, and the frames after it complete normally.
//
// Every fragment must agree with the first one stored for its frame (fragment count, frame
// bytes, width, height, codec, quality, capture time) and with the layout VideoFragmenter
// produces (fragment i at offset i * S with S bytes, the last one with 1..S bytes, S the same for
// the whole frame); otherwise it is rejected (fragments_inconsistent). Fragments that tile the
// frame this way and are all present cover every byte exactly once, so a completed frame never
// holds bytes of an earlier frame. There is no checksum: a well-formed fragment with another
// frame's id is taken as that frame's (authentication is a later protocol version's job).
//
// The ids of the last frames completed or given up are remembered (historySize()): later
// fragments of a completed frame count as fragments_duplicate, of a dropped, stale or too large
// frame as fragments_late, so each frame is counted once (as long as its fragments arrive within
// historySize() frames of each other). A frame id kFrameIdWindow or more behind the newest
// completed one is taken as a restarted sender's and accepted as a new frame, so a sender that
// restarts its numbering, or one stray id, stalls the stream for at most kFrameIdWindow frames
// (reset() forgets everything at once, e.g. when the peer changes).
//
// Single-threaded: one receiving thread owns the reassembler and its plain counters.
//
//   tele::net::FrameReassembler reasm(4, 1 << 20, tele::msToNs(500));
//   // per datagram on the video socket:
//   tele::net::Message m;
//   if (decode(datagram, m) == DecodeError::kOk) {
//     if (const auto* f = std::get_if<tele::net::VideoFragmentMsg>(&m.payload)) {
//       if (reasm.add(*f, t_ns) == tele::net::FrameReassembler::Result::kCompleted) {
//         consume(*reasm.completed());  // copy or decode now
//       }
//     }
//   }
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "tele/core/fixed_ring.hpp"
#include "tele/net/wire.hpp"

namespace tele::net {

// A reassembled frame; a view into the reassembler (see the ownership rule above).
struct CompletedFrame {
  uint32_t frame_id = 0;
  int64_t capture_ns = 0;   // slave clock, when the frame was captured
  int64_t first_ns = 0;     // receiver clock, when its first fragment arrived
  int64_t complete_ns = 0;  // receiver clock, when its last fragment arrived
  uint16_t width = 0;       // px
  uint16_t height = 0;      // px
  uint8_t quality = 0;
  VideoCodec codec = VideoCodec::kJpeg;
  std::span<const uint8_t> bytes;  // the encoded frame, frame_bytes long
};

// Plain counters, owned by the receiving thread.
struct ReassemblyCounters {
  uint64_t frames_completed = 0;
  uint64_t frames_dropped = 0;          // incomplete frames given up: the sum of the next three
  uint64_t frames_evicted = 0;          //   slot needed for another frame
  uint64_t frames_expired = 0;          //   timeout
  uint64_t frames_superseded = 0;       //   a newer frame completed first
  uint64_t frames_stale = 0;            // first seen after a newer frame had completed; not stored
  uint64_t frames_too_large = 0;        // > max frame bytes or > kMaxFragments fragments
  uint64_t fragments_received = 0;      // every add()
  uint64_t fragments_duplicate = 0;     // already stored, or of a frame already completed
  uint64_t fragments_inconsistent = 0;  // contradicts its frame's first fragment or the layout
  uint64_t fragments_late = 0;          // of a frame already dropped, stale or too large
};

class FrameReassembler {
 public:
  // Bits in each slot's fragment bitmap: the most fragments a frame may have (with full-size
  // datagrams, 4096 * kMaxVideoFragmentData = 5.8 MB); frames needing more are too large.
  static constexpr size_t kMaxFragments = 4096;
  // How far (in frame ids) behind the newest completed frame a frame counts as stale rather than
  // as the first frame of a restarted sender.
  static constexpr uint32_t kFrameIdWindow = 256;
  static constexpr int64_t kDefaultTimeout_ns = 500'000'000;

  enum class Result : uint8_t {
    kStored,        // stored; its frame is still incomplete
    kCompleted,     // stored, and it completed its frame: see completed()
    kDuplicate,     // ignored: already stored, or its frame already completed
    kLate,          // ignored: its frame was already dropped, stale or too large
    kStale,         // ignored: its frame is older than the newest completed one
    kInconsistent,  // rejected: disagrees with its frame's first fragment or the layout
    kTooLarge,      // rejected: frame larger than max frame bytes or kMaxFragments fragments
  };

  // Allocates slot_count slots of max_frame_bytes each. Throws tele::Error when slot_count is 0,
  // max_frame_bytes exceeds kMaxFrameBytes or timeout_ns is not positive. Not real-time.
  FrameReassembler(size_t slot_count, size_t max_frame_bytes,
                   int64_t timeout_ns = kDefaultTimeout_ns);

  // Offers one decoded fragment that arrived at arrival_ns (receiver's monotonic clock).
  // Releases the previously completed frame first, then expires timed-out frames. Never
  // allocates; hostile input safe (checks everything the decoder checks again). Real-time safe.
  Result add(const VideoFragmentMsg& fragment, int64_t arrival_ns) noexcept;

  // The frame completed by the last add(), or null (none, or released). Real-time safe.
  [[nodiscard]] const CompletedFrame* completed() const noexcept {
    return has_completed_ ? &completed_ : nullptr;
  }
  // Gives the completed frame's slot back before the next add(). Real-time safe.
  void release() noexcept;

  // Drops incomplete frames whose first fragment arrived more than the timeout before now_ns;
  // returns how many. Does not touch the completed frame. Real-time safe.
  size_t expire(int64_t now_ns) noexcept;

  // Drops every frame (uncounted) and forgets the frame-id history, e.g. for a new sender;
  // counters are kept. Real-time safe.
  void reset() noexcept;

  [[nodiscard]] const ReassemblyCounters& counters() const noexcept { return counters_; }
  // Frames with at least one fragment stored and not yet complete.
  [[nodiscard]] size_t pendingFrames() const noexcept;
  [[nodiscard]] size_t slotCount() const noexcept { return slots_.size(); }
  [[nodiscard]] size_t maxFrameBytes() const noexcept { return max_frame_bytes_; }
  [[nodiscard]] int64_t timeoutNs() const noexcept { return timeout_ns_; }
  [[nodiscard]] size_t historySize() const noexcept { return history_.capacity(); }

 private:
  enum class SlotState : uint8_t { kFree, kFilling, kCompleted };
  enum class Fate : uint8_t { kCompleted, kGivenUp };

  struct Slot {
    SlotState state = SlotState::kFree;
    uint32_t frame_id = 0;
    uint16_t fragment_count = 0;
    uint16_t received = 0;
    uint32_t frame_bytes = 0;
    uint32_t stride = 0;  // data bytes per fragment but the last
    int64_t capture_ns = 0;
    int64_t first_ns = 0;
    uint16_t width = 0;
    uint16_t height = 0;
    uint8_t quality = 0;
    VideoCodec codec = VideoCodec::kJpeg;
    uint8_t* bytes = nullptr;  // max_frame_bytes_ of storage_
    std::array<uint64_t, kMaxFragments / 64> received_bits{};
  };

  struct Retired {
    uint32_t frame_id = 0;
    Fate fate = Fate::kGivenUp;
  };

  Result store(Slot& s, const VideoFragmentMsg& f, int64_t arrival_ns) noexcept;
  Slot* findFilling(uint32_t frame_id) noexcept;
  const Retired* findRetired(uint32_t frame_id) const noexcept;
  Slot& openSlot(const VideoFragmentMsg& f, uint32_t stride, int64_t arrival_ns) noexcept;
  void dropSlot(Slot& s, uint64_t& reason) noexcept;
  void retire(uint32_t frame_id, Fate fate) noexcept;

  size_t max_frame_bytes_;
  int64_t timeout_ns_;
  std::vector<uint8_t> storage_;
  std::vector<Slot> slots_;
  FixedRing<Retired> history_;  // the ids of the last frames completed or given up
  bool have_newest_ = false;
  uint32_t newest_completed_ = 0;
  bool has_completed_ = false;
  Slot* completed_slot_ = nullptr;
  CompletedFrame completed_;
  ReassemblyCounters counters_;
};

}  // namespace tele::net
