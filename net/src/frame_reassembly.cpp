#include "tele/net/frame_reassembly.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "tele/core/error.hpp"

namespace tele::net {

namespace {

// The stride S (data bytes of every fragment but the last) that fragment f implies under the
// layout VideoFragmenter produces, or -1 when f contradicts it. For a one-fragment frame the
// stride is the frame size. The checks also bound every write: offset + size <= frame_bytes.
int64_t layoutStride(const VideoFragmentMsg& f) noexcept {
  const uint64_t n = f.data.size();
  const uint64_t count = f.fragment_count;
  const uint64_t index = f.fragment_index;
  const uint64_t offset = f.offset;
  const uint64_t total = f.frame_bytes;
  if (count == 0 || index >= count || n > total || offset + n > total) return -1;
  if (count == 1) return offset == 0 && n == total ? static_cast<int64_t>(total) : -1;
  if (n == 0) return -1;
  if (index + 1 < count) {
    // Full fragment: at i * S, and the frame is longer than count - 1 of them, at most count.
    if (offset != index * n || (count - 1) * n >= total || count * n < total) return -1;
    return static_cast<int64_t>(n);
  }
  // Last fragment: the rest of the frame, 1..S bytes, after count - 1 full ones.
  if (offset % (count - 1) != 0 || offset + n != total) return -1;
  const uint64_t stride = offset / (count - 1);
  if (n > stride) return -1;
  return static_cast<int64_t>(stride);
}

}  // namespace

FrameReassembler::FrameReassembler(size_t slot_count, size_t max_frame_bytes, int64_t timeout_ns)
    : max_frame_bytes_(max_frame_bytes),
      timeout_ns_(timeout_ns),
      history_(std::max<size_t>(64, 4 * slot_count)) {
  if (slot_count == 0) throw Error("frame reassembler: slot count must be at least 1");
  if (max_frame_bytes > kMaxFrameBytes) {
    throw Error("frame reassembler: max frame bytes " + std::to_string(max_frame_bytes) +
                " exceeds " + std::to_string(kMaxFrameBytes));
  }
  if (timeout_ns <= 0) throw Error("frame reassembler: timeout must be positive");
  storage_.resize(slot_count * max_frame_bytes);
  slots_.resize(slot_count);
  for (size_t i = 0; i < slot_count; ++i) slots_[i].bytes = storage_.data() + i * max_frame_bytes;
}

FrameReassembler::Result FrameReassembler::add(const VideoFragmentMsg& f,
                                               int64_t arrival_ns) noexcept {
  ++counters_.fragments_received;
  release();
  expire(arrival_ns);

  const int64_t stride = layoutStride(f);
  if (Slot* s = findFilling(f.frame_id)) {
    if (stride < 0 || f.fragment_count != s->fragment_count || f.frame_bytes != s->frame_bytes ||
        f.width != s->width || f.height != s->height || f.codec != s->codec ||
        f.quality != s->quality || f.capture_ns != s->capture_ns ||
        static_cast<uint32_t>(stride) != s->stride) {
      ++counters_.fragments_inconsistent;
      return Result::kInconsistent;
    }
    return store(*s, f, arrival_ns);
  }

  if (const Retired* r = findRetired(f.frame_id)) {
    if (r->fate == Fate::kCompleted) {
      ++counters_.fragments_duplicate;
      return Result::kDuplicate;
    }
    ++counters_.fragments_late;
    return Result::kLate;
  }

  // Not newer than the newest completed frame: stale, unless so far behind that the sender must
  // have restarted its numbering (then it is a new frame; the history ages out by itself).
  if (have_newest_) {
    const int32_t d = seqDiff(f.frame_id, newest_completed_);
    if (d <= 0 && d > -static_cast<int32_t>(kFrameIdWindow)) {
      ++counters_.frames_stale;
      retire(f.frame_id, Fate::kGivenUp);
      return Result::kStale;
    }
  }

  if (stride < 0 || f.width == 0 || f.height == 0 || f.codec != VideoCodec::kJpeg) {
    ++counters_.fragments_inconsistent;
    return Result::kInconsistent;
  }
  if (f.frame_bytes > max_frame_bytes_ || f.fragment_count > kMaxFragments) {
    ++counters_.frames_too_large;
    retire(f.frame_id, Fate::kGivenUp);
    return Result::kTooLarge;
  }
  return store(openSlot(f, static_cast<uint32_t>(stride), arrival_ns), f, arrival_ns);
}

FrameReassembler::Result FrameReassembler::store(Slot& s, const VideoFragmentMsg& f,
                                                 int64_t arrival_ns) noexcept {
  uint64_t& word = s.received_bits[f.fragment_index / 64];
  const uint64_t bit = uint64_t{1} << (f.fragment_index % 64);
  if ((word & bit) != 0) {
    ++counters_.fragments_duplicate;
    return Result::kDuplicate;
  }
  word |= bit;
  if (!f.data.empty()) std::memcpy(s.bytes + f.offset, f.data.data(), f.data.size());
  if (++s.received < s.fragment_count) return Result::kStored;

  // Complete: expose it, then drop every incomplete frame it overtook.
  s.state = SlotState::kCompleted;
  completed_slot_ = &s;
  completed_.frame_id = s.frame_id;
  completed_.capture_ns = s.capture_ns;
  completed_.first_ns = s.first_ns;
  completed_.complete_ns = arrival_ns;
  completed_.width = s.width;
  completed_.height = s.height;
  completed_.quality = s.quality;
  completed_.codec = s.codec;
  completed_.bytes = std::span<const uint8_t>(s.bytes, s.frame_bytes);
  has_completed_ = true;
  ++counters_.frames_completed;
  have_newest_ = true;
  newest_completed_ = s.frame_id;
  retire(s.frame_id, Fate::kCompleted);
  for (Slot& o : slots_) {
    if (o.state != SlotState::kFilling) continue;
    const int32_t d = seqDiff(o.frame_id, newest_completed_);
    if (d < 0 && d > -static_cast<int32_t>(kFrameIdWindow)) {
      dropSlot(o, counters_.frames_superseded);
    }
  }
  return Result::kCompleted;
}

FrameReassembler::Slot& FrameReassembler::openSlot(const VideoFragmentMsg& f, uint32_t stride,
                                                   int64_t arrival_ns) noexcept {
  Slot* slot = nullptr;
  for (Slot& s : slots_) {
    if (s.state == SlotState::kFree) {
      slot = &s;
      break;
    }
  }
  if (slot == nullptr) {
    // Every slot holds an incomplete frame (the completed one was released by add()): evict the
    // one that started first.
    slot = &slots_.front();
    for (Slot& s : slots_) {
      if (s.first_ns < slot->first_ns ||
          (s.first_ns == slot->first_ns && seqDiff(s.frame_id, slot->frame_id) < 0)) {
        slot = &s;
      }
    }
    dropSlot(*slot, counters_.frames_evicted);
  }
  Slot& s = *slot;
  s.state = SlotState::kFilling;
  s.frame_id = f.frame_id;
  s.fragment_count = f.fragment_count;
  s.received = 0;
  s.frame_bytes = f.frame_bytes;
  s.stride = stride;
  s.capture_ns = f.capture_ns;
  s.first_ns = arrival_ns;
  s.width = f.width;
  s.height = f.height;
  s.quality = f.quality;
  s.codec = f.codec;
  const size_t words = (size_t{f.fragment_count} + 63) / 64;
  std::fill_n(s.received_bits.begin(), words, uint64_t{0});
  return s;
}

void FrameReassembler::release() noexcept {
  if (completed_slot_ != nullptr) completed_slot_->state = SlotState::kFree;
  completed_slot_ = nullptr;
  has_completed_ = false;
  completed_ = CompletedFrame{};
}

size_t FrameReassembler::expire(int64_t now_ns) noexcept {
  size_t n = 0;
  for (Slot& s : slots_) {
    if (s.state == SlotState::kFilling && now_ns - s.first_ns > timeout_ns_) {
      dropSlot(s, counters_.frames_expired);
      ++n;
    }
  }
  return n;
}

void FrameReassembler::reset() noexcept {
  release();
  for (Slot& s : slots_) s.state = SlotState::kFree;
  history_.clear();
  have_newest_ = false;
}

size_t FrameReassembler::pendingFrames() const noexcept {
  return static_cast<size_t>(std::count_if(
      slots_.begin(), slots_.end(), [](const Slot& s) { return s.state == SlotState::kFilling; }));
}

FrameReassembler::Slot* FrameReassembler::findFilling(uint32_t frame_id) noexcept {
  for (Slot& s : slots_) {
    if (s.state == SlotState::kFilling && s.frame_id == frame_id) return &s;
  }
  return nullptr;
}

const FrameReassembler::Retired* FrameReassembler::findRetired(uint32_t frame_id) const noexcept {
  for (size_t i = 0; i < history_.size(); ++i) {
    if (history_[i].frame_id == frame_id) return &history_[i];
  }
  return nullptr;
}

void FrameReassembler::dropSlot(Slot& s, uint64_t& reason) noexcept {
  ++reason;
  ++counters_.frames_dropped;
  retire(s.frame_id, Fate::kGivenUp);
  s.state = SlotState::kFree;
}

void FrameReassembler::retire(uint32_t frame_id, Fate fate) noexcept {
  history_.push(Retired{frame_id, fate});
}

}  // namespace tele::net
