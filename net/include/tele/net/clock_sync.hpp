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

}  // namespace tele::net
