// Clock offset and round-trip estimation between master and slave, NTP-style.
//
// The master stamps a ping at t1 (its clock); the slave stamps its arrival t2 and the pong's
// departure t3 (slave clock); the master stamps the pong's arrival t4. For each exchange
//   offset = ((t2 - t1) + (t3 - t4)) / 2     (slave clock minus master clock)
//   rtt    = (t4 - t1) - (t3 - t2)
// A sample whose legs were delayed unequally is biased by half the difference. The estimate keeps
// the last kWindow exchanges, discards the slower half (queueing shows up as a longer round
// trip, as in NTP's clock filter) and takes the median offset of the rest, which averages out
// symmetric jitter. Not real-time: runs on the network thread.
//
//   tele::net::ClockSync sync;
//   sync.addSample(t1, t2, t3, t4);
//   int64_t t_master = t_slave - sync.estimate().offset_ns;
//
// PingLedger remembers the pings in flight, so that only the answer to a ping we sent counts,
// once, however long the link: it holds every ping of the last kMaxRoundTripNs at the fastest
// ping period a profile allows.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace tele::net {

struct ClockEstimate {
  bool valid = false;
  int64_t offset_ns = 0;    // slave clock minus master clock
  int64_t rtt_ns = 0;       // median round trip of the faster half of the window
  int64_t rtt_last_ns = 0;  // round trip of the newest sample
  uint64_t samples = 0;     // exchanges accepted so far
};

class ClockSync {
 public:
  static constexpr int kWindow = 64;
  // Exchanges with a longer round trip or turnaround are refused (10 s).
  static constexpr int64_t kMaxRoundTripNs = 10'000'000'000;

  // Adds one exchange; false (and ignored) when its timestamps are inconsistent: t4 < t1, t3 < t2,
  // a negative round trip, a round trip or turnaround beyond kMaxRoundTripNs, or differences
  // that overflow.
  bool addSample(int64_t t1, int64_t t2, int64_t t3, int64_t t4) noexcept;
  [[nodiscard]] const ClockEstimate& estimate() const noexcept { return est_; }
  [[nodiscard]] uint64_t rejected() const noexcept { return rejected_; }

 private:
  struct Sample {
    int64_t offset_ns;
    int64_t rtt_ns;
  };
  std::array<Sample, kWindow> window_{};
  int filled_ = 0;
  int next_ = 0;
  uint64_t rejected_ = 0;
  ClockEstimate est_;
};

// The master's pings in flight, keyed by id. Not real-time: runs on the network thread.
class PingLedger {
 public:
  // Pings are sent at least this far apart (net.clock_sync_ms >= 10 ms and the filling rate).
  static constexpr int64_t kMinPeriodNs = 10'000'000;
  static constexpr size_t kSlots = 1024;
  static_assert(static_cast<int64_t>(kSlots) * kMinPeriodNs >= ClockSync::kMaxRoundTripNs,
                "a ping must stay matchable for the longest round trip ClockSync accepts");

  // Records a ping sent at t1 (master clock); returns its id (never 0).
  uint32_t sent(int64_t t1) noexcept;
  // True once for the pong of a ping we sent (same id, same t1) and still remember; false for a
  // duplicate, a forgery or an answer older than kSlots pings.
  bool answered(uint32_t id, int64_t t1) noexcept;
  // Pings sent and not (yet) answered among the last kSlots.
  [[nodiscard]] size_t inFlight() const noexcept { return in_flight_; }

 private:
  struct Slot {
    uint32_t id = 0;
    int64_t t1 = 0;
  };
  std::array<Slot, kSlots> slots_{};
  uint32_t last_id_ = 0;
  size_t in_flight_ = 0;
};

}  // namespace tele::net
