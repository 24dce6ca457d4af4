// Aligns a periodic loop's phase to the arrivals of a stream of the same rate.
//
// The master's haptic tick and the slave's FT samples both run at 1 kHz on unrelated phases, so
// without alignment an FT sample waits a fixed but arbitrary 0..1 ms for the tick that renders
// it. The aligner watches how long each consumed sample waited (tick deadline minus arrival),
// and every kWindow ticks nudges the loop's phase so that the 10th percentile of that wait is
// `margin`: the tick comes just after the samples, whatever the phase was. Waits are treated as
// angles on the period's circle, so a cluster straddling the tick is handled. Real-time safe.
#pragma once

#include <array>
#include <cstdint>

namespace tele {

class PhaseAligner {
 public:
  static constexpr int kWindow = 64;

  PhaseAligner(int64_t period_ns, int64_t margin_ns, bool enabled);

  // Once per tick: `consumed` says whether a new sample was rendered, `arrival_ns` when it came
  // in. Returns the phase shift (ns) to add to later deadlines. Real-time safe.
  int64_t onTick(int64_t deadline_ns, bool consumed, int64_t arrival_ns) noexcept;

  [[nodiscard]] bool enabled() const noexcept { return enabled_; }
  [[nodiscard]] int64_t totalShiftNs() const noexcept { return total_shift_ns_; }
  [[nodiscard]] uint64_t corrections() const noexcept { return corrections_; }
  // 10th percentile of the wait in the last full window (ns).
  [[nodiscard]] int64_t lastWaitP10Ns() const noexcept { return last_p10_ns_; }

 private:
  int64_t period_ns_;
  int64_t margin_ns_;
  bool enabled_;
  std::array<int64_t, kWindow> waits_{};
  int n_waits_ = 0;
  int ticks_ = 0;
  int64_t total_shift_ns_ = 0;
  uint64_t corrections_ = 0;
  int64_t last_p10_ns_ = 0;
};

}  // namespace tele
