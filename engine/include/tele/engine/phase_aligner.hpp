// Aligns a periodic loop's phase to the arrivals of a stream of the same rate.
//
// The master's haptic tick and the slave's FT samples both run at 1 kHz on unrelated phases, so
// an FT sample waits for the tick that renders it. The sample's delay to the force is its
// network delay d (arrival minus sensing) rounded up to the tick grid, and rounding up is
// monotone: each quantile of the delay is that quantile of d rounded up. So only two phases are
// worth having: a margin after the median of d (the median waits the margin, the 99th percentile
// a period minus the spread's remainder modulo the period) or a margin after its 99th percentile
// (the tail waits the margin, the median the remainder). Every phase in between is later for
// both. The aligner follows the median of d with a stochastic-approximation estimator (each
// sample moves it a step towards its quantile: steady under the bursts an order-keeping jitter
// makes, and it tracks a drift between the two hosts' clocks) and the spread, the 99th
// percentile of d minus the median at the sample's arrival, exactly over the last kSpreadWindow
// samples taken (superseded ones too). Every kWindow ticks it moves the ticks to `margin` after
// whichever of the two the sum of both quantiles' waits favours: the tail while the remainder is
// under half a period. Neither quantile then waits longer than at an arbitrary phase, which adds
// about half a period to each. A steady stream waits about the margin. It starts over when d leaves
// the median by more than kRestartNs for kRestartSamples samples in a row (the sender restarted
// with another clock, or the link changed), and holds still while the ticks' phase against the
// sensing instants is not coherent (a stream at another rate). (Aligning to the early arrivals,
// as a 10th percentile did, left the median of a stream jittered by more than a period waiting
// most of one.) Real-time safe.
//
// One thread calls it (the haptic loop's, through HapticForce, which publishes its figures for
// the others); it owns nothing shared.
//
//   PhaseAligner aligner(1'000'000, 50'000, true);
//   // per sample taken in a tick:  aligner.taken(tick.deadline_ns, arrival_ns, sensed_ns);
//   // once per tick:               deadline_shift_ns = aligner.onTick();
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>

#include "tele/core/fixed_ring.hpp"

namespace tele {

class PhaseAligner {
 public:
  static constexpr int kWindow = 256;                // ticks between corrections
  static constexpr int64_t kQuantileStepNs = 1'000;  // an estimate's step per sample
  static constexpr int64_t kStartStepNs = 20'000;    // the same while the first samples come
  static constexpr int kStartSamples = 2048;
  static constexpr int64_t kRestartNs = 5'000'000;
  static constexpr int kRestartSamples = 256;
  static constexpr int kSpreadWindow = 2048;  // samples the spread is taken over

  PhaseAligner(int64_t period_ns, int64_t margin_ns, bool enabled);

  // One sample taken in the tick due at `deadline_ns`: when it became available to this loop
  // (this loop's clock) and when it was sensed (the sender's clock; a constant offset does not
  // matter). Real-time safe.
  void taken(int64_t deadline_ns, int64_t arrival_ns, int64_t sensed_ns) noexcept;
  // Once per tick, after its samples: the phase shift (ns) to add to later deadlines.
  // Real-time safe.
  int64_t onTick() noexcept;

  [[nodiscard]] bool enabled() const noexcept { return enabled_; }
  [[nodiscard]] int64_t totalShiftNs() const noexcept { return total_shift_ns_; }
  [[nodiscard]] uint64_t corrections() const noexcept { return corrections_; }
  // In the last full window: how long the median sample waited from arrival to its tick (ns).
  [[nodiscard]] int64_t lastWaitP50Ns() const noexcept { return last_wait_p50_ns_; }
  // The spread of the network delay, 99th percentile minus median (ns, >= 0), at the last
  // correction.
  [[nodiscard]] int64_t spreadNs() const noexcept { return spread_ns_; }
  // How often the estimates started over.
  [[nodiscard]] uint64_t restarts() const noexcept { return restarts_; }

 private:
  int64_t period_ns_;
  int64_t margin_ns_;
  bool enabled_;
  // The network delay's (arrival - sensed) median, estimated; the excesses over it of the last
  // kSpreadWindow samples (ns, clamped) and their 99th percentile; and the ticks' phase
  // against the sensing instants (deadline - sensed) summed on the unit circle this window.
  int64_t delays_seen_ = 0;
  double delay_p50_ns_ = 0.0;
  FixedRing<int32_t> excess_{static_cast<size_t>(kSpreadWindow)};
  std::array<int32_t, kSpreadWindow> scratch_{};
  int64_t spread_ns_ = 0;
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
