// Aligns a periodic loop's phase to the arrivals of a stream of the same rate.
//
// The master's haptic tick and the slave's FT samples both run at 1 kHz on unrelated phases, so
// an FT sample waits for the tick that renders it. The sample's delay to the force is its
// network delay d (arrival minus sensing) rounded up to the tick grid, and rounding up is
// monotone: each quantile of the delay is that quantile of d rounded up. The aligner follows the
// median of d and the 99th percentile of d minus that median (the spread; so that a drift
// between the two hosts' clocks moves only the median) over the samples taken, superseded ones
// too, with stochastic-approximation estimators (each sample moves an estimate a step towards
// its quantile: steady under the bursts an order-keeping jitter makes). Every kWindow ticks it
// moves the ticks to `margin` after the median, or after the 99th percentile when that costs the
// median at most a quarter of a period (the tail then waits the margin too; after the median it
// waits up to a period). A steady stream waits about the margin. It starts over when d leaves
// the median by more than kRestartNs for kRestartSamples samples in a row (the sender restarted
// with another clock, or the link changed), and holds still while the ticks' phase against the
// sensing instants is not coherent (a stream at another rate). (Aligning to the early arrivals,
// as a 10th percentile did, left the median of a stream jittered by more than a period waiting
// most of one.) Real-time safe.
//
//   PhaseAligner aligner(1'000'000, 50'000, true);
//   // per sample taken in a tick:  aligner.taken(tick.deadline_ns, arrival_ns, sensed_ns);
//   // once per tick:               deadline_shift_ns = aligner.onTick();
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace tele {

class PhaseAligner {
 public:
  static constexpr int kWindow = 256;                // ticks between corrections
  static constexpr int64_t kQuantileStepNs = 1'000;  // an estimate's step per sample
  static constexpr int64_t kStartStepNs = 20'000;    // the same while the first samples come
  static constexpr int kStartSamples = 2048;
  static constexpr int64_t kRestartNs = 5'000'000;
  static constexpr int kRestartSamples = 256;

  PhaseAligner(int64_t period_ns, int64_t margin_ns, bool enabled);

  // One sample taken in the tick due at `deadline_ns`: when it arrived (this loop's clock) and
  // when it was sensed (the sender's clock; a constant offset does not matter). Real-time safe.
  void taken(int64_t deadline_ns, int64_t arrival_ns, int64_t sensed_ns) noexcept;
  // Once per tick, after its samples: the phase shift (ns) to add to later deadlines.
  // Real-time safe.
  int64_t onTick() noexcept;

  [[nodiscard]] bool enabled() const noexcept { return enabled_; }
  [[nodiscard]] int64_t totalShiftNs() const noexcept { return total_shift_ns_; }
  [[nodiscard]] uint64_t corrections() const noexcept { return corrections_; }
  // In the last full window: how long the median sample waited from arrival to its tick (ns).
  [[nodiscard]] int64_t lastWaitP50Ns() const noexcept { return last_wait_p50_ns_; }
  // The estimated spread of the network delay, 99th percentile minus median (ns, >= 0).
  [[nodiscard]] int64_t spreadNs() const noexcept {
    return std::max<int64_t>(0, std::llround(spread_ns_));
  }
  // How often the estimates started over.
  [[nodiscard]] uint64_t restarts() const noexcept { return restarts_; }

 private:
  int64_t period_ns_;
  int64_t margin_ns_;
  bool enabled_;
  // The network delay's (arrival - sensed) median and the 99th percentile of its excess over the
  // median, estimated; and the ticks' phase against the sensing instants (deadline - sensed)
  // summed on the unit circle this window.
  int64_t delays_seen_ = 0;
  double delay_p50_ns_ = 0.0;
  double spread_ns_ = 0.0;
  int outliers_ = 0;  // consecutive samples beyond kRestartNs from the median
  uint64_t restarts_ = 0;
  int n_ = 0;  // samples this window
  double phase_c_ = 0.0;
  double phase_s_ = 0.0;
  int ticks_ = 0;
  int64_t total_shift_ns_ = 0;
  uint64_t corrections_ = 0;
  int64_t last_wait_p50_ns_ = 0;
  bool serve_p99_ = false;  // the ticks follow the 99th percentile, not the median
};

}  // namespace tele
