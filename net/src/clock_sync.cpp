#include "tele/net/clock_sync.hpp"

#include <algorithm>

namespace tele::net {

bool ClockSync::addSample(int64_t t1, int64_t t2, int64_t t3, int64_t t4) noexcept {
  // Hostile or corrupt timestamps: refuse anything whose differences overflow or whose round
  // trip and turnaround are not plausible, before using them.
  int64_t up = 0;
  int64_t down = 0;
  if (t4 < t1 || t3 < t2 || t4 - t1 > kMaxRoundTripNs || t3 - t2 > kMaxRoundTripNs ||
      __builtin_sub_overflow(t2, t1, &up) || __builtin_sub_overflow(t3, t4, &down)) {
    ++rejected_;
    return false;
  }
  const int64_t rtt = (t4 - t1) - (t3 - t2);
  if (rtt < 0) {
    ++rejected_;
    return false;
  }
  // Halve each difference before adding so large clock offsets cannot overflow.
  const int64_t offset = up / 2 + down / 2;
  window_[static_cast<size_t>(next_)] = Sample{offset, rtt};
  next_ = (next_ + 1) % kWindow;
  if (filled_ < kWindow) ++filled_;

  // Keep the faster half of the window (at least one), then take medians.
  std::array<Sample, kWindow> s{};
  std::copy_n(window_.begin(), filled_, s.begin());
  const int keep = std::max(1, filled_ / 2);
  std::sort(s.begin(), s.begin() + filled_,
            [](const Sample& a, const Sample& b) { return a.rtt_ns < b.rtt_ns; });
  std::array<int64_t, kWindow> offsets{};
  for (int i = 0; i < keep; ++i)
    offsets[static_cast<size_t>(i)] = s[static_cast<size_t>(i)].offset_ns;
  std::nth_element(offsets.begin(), offsets.begin() + keep / 2, offsets.begin() + keep);
  est_.valid = true;
  est_.offset_ns = offsets[static_cast<size_t>(keep / 2)];
  est_.rtt_ns = s[static_cast<size_t>(keep / 2)].rtt_ns;
  est_.rtt_last_ns = rtt;
  ++est_.samples;
  return true;
}

uint32_t PingLedger::sent(int64_t t1) noexcept {
  if (++last_id_ == 0) ++last_id_;
  Slot& slot = slots_[last_id_ % kSlots];
  if (slot.id == 0) ++in_flight_;
  slot = Slot{last_id_, t1};
  return last_id_;
}

bool PingLedger::answered(uint32_t id, int64_t t1) noexcept {
  Slot& slot = slots_[id % kSlots];
  if (id == 0 || slot.id != id || slot.t1 != t1) return false;
  slot.id = 0;
  --in_flight_;
  return true;
}

}  // namespace tele::net
