#include "tele/engine/phase_aligner.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>

namespace tele {

namespace {
// Wraps x into [-period/2, period/2).
int64_t wrap(int64_t x, int64_t period) {
  x %= period;
  if (x < -period / 2) x += period;
  if (x >= period / 2) x -= period;
  return x;
}

// x modulo period, in [0, period).
int64_t modp(int64_t x, int64_t period) {
  x %= period;
  return x < 0 ? x + period : x;
}
}  // namespace

PhaseAligner::PhaseAligner(int64_t period_ns, int64_t margin_ns, bool enabled)
    : period_ns_(period_ns), margin_ns_(margin_ns), enabled_(enabled) {}

void PhaseAligner::taken(int64_t deadline_ns, int64_t arrival_ns, int64_t sensed_ns) noexcept {
  if (!enabled_) return;
  // The sensing time comes off the wire: a value whose differences overflow is no sample.
  int64_t delay = 0;
  int64_t lateness = 0;
  if (__builtin_sub_overflow(arrival_ns, sensed_ns, &delay) ||
      __builtin_sub_overflow(deadline_ns, sensed_ns, &lateness)) {
    return;
  }
  const auto d = static_cast<double>(delay);
  // A long run of samples far from the median: another clock or another link; start over.
  outliers_ = delays_seen_ > 0 && std::abs(d - delay_p50_ns_) > static_cast<double>(kRestartNs)
                  ? outliers_ + 1
                  : 0;
  if (outliers_ >= kRestartSamples) {
    delays_seen_ = 0;
    excess_.clear();
    outliers_ = 0;
    ++restarts_;
  }
  if (delays_seen_++ == 0) delay_p50_ns_ = d;
  // The median's estimate moves half a step up when a value is above it and half a step down
  // otherwise: it settles where half the values are below it.
  const auto step =
      static_cast<double>(delays_seen_ <= kStartSamples ? kStartStepNs : kQuantileStepNs);
  const double excess = d - delay_p50_ns_;
  delay_p50_ns_ += step * (excess > 0 ? 0.5 : -0.5);
  constexpr double kLimit = 2e9;  // an excess beyond 2 s is clamped (it counts as a large one)
  excess_.push(static_cast<int32_t>(std::clamp(excess, -kLimit, kLimit)));
  ++n_;
  // The ticks' phase against the sensing instants: one value on the period's circle (the sender
  // ticks periodically too), averaged as an angle.
  const double k = 2.0 * std::numbers::pi / static_cast<double>(period_ns_);
  const auto x = static_cast<double>(modp(lateness, period_ns_));
  phase_c_ += std::cos(k * x);
  phase_s_ += std::sin(k * x);
}

int64_t PhaseAligner::onTick() noexcept {
  if (!enabled_ || ++ticks_ < kWindow) return 0;
  const int n = n_;
  const double k = 2.0 * std::numbers::pi / static_cast<double>(period_ns_);
  const int64_t phase =
      modp(static_cast<int64_t>(std::llround(std::atan2(phase_s_, phase_c_) / k)), period_ns_);
  const double coherence = n > 0 ? std::hypot(phase_c_, phase_s_) / n : 0.0;
  ticks_ = 0;
  n_ = 0;
  phase_c_ = phase_s_ = 0.0;
  // Only a stream that feeds (nearly) every tick, at the ticks' rate, has a phase to align to.
  if (n < kWindow * 3 / 4 || coherence < 0.5) return 0;

  // The spread, exactly over the window (a copy, partially sorted: some 20 us every kWindow
  // ticks).
  const size_t count = excess_.size();
  for (size_t i = 0; i < count; ++i) scratch_[i] = excess_[i];
  const auto at = static_cast<std::ptrdiff_t>(count * 99 / 100);
  std::nth_element(scratch_.begin(), scratch_.begin() + at,
                   scratch_.begin() + static_cast<std::ptrdiff_t>(count));
  spread_ns_ = std::max<int64_t>(0, scratch_[static_cast<size_t>(at)]);

  // A tick a margin after the 99th percentile's arrival makes the median wait the spread's
  // remainder modulo the period; one a margin after the median's makes the tail wait the rest of
  // that period. The smaller of the two wins (hysteresis against flapping at half a period).
  const auto p50 = static_cast<int64_t>(std::llround(delay_p50_ns_));
  const int64_t p99 = p50 + spread_ns_;
  last_wait_p50_ns_ = modp(phase - p50, period_ns_);
  const int64_t remainder = modp(spread_ns_, period_ns_);
  const int64_t hysteresis = period_ns_ / 20;
  if (!serve_p99_ && remainder < period_ns_ / 2 - hysteresis) serve_p99_ = true;
  if (serve_p99_ && remainder > period_ns_ / 2 + hysteresis) serve_p99_ = false;
  const int64_t target = (serve_p99_ ? p99 : p50) + margin_ns_;

  // A positive error means the ticks come too late after the target.
  const int64_t error = wrap(phase - target, period_ns_);
  const int64_t deadband = period_ns_ / 50;
  if (std::abs(error) <= deadband) return 0;
  const int64_t max_step = period_ns_ / 5;
  const int64_t shift = std::clamp<int64_t>(-(error * 7) / 10, -max_step, max_step);
  total_shift_ns_ += shift;
  ++corrections_;
  return shift;
}

}  // namespace tele
