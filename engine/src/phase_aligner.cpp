#include "tele/engine/phase_aligner.hpp"

#include <algorithm>
#include <cmath>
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
}  // namespace

PhaseAligner::PhaseAligner(int64_t period_ns, int64_t margin_ns, bool enabled)
    : period_ns_(period_ns), margin_ns_(margin_ns), enabled_(enabled) {}

int64_t PhaseAligner::onTick(int64_t deadline_ns, bool consumed, int64_t arrival_ns) noexcept {
  if (!enabled_) return 0;
  if (consumed && n_waits_ < kWindow)
    waits_[static_cast<size_t>(n_waits_++)] = deadline_ns - arrival_ns;
  if (++ticks_ < kWindow) return 0;
  const int n = n_waits_;
  ticks_ = 0;
  n_waits_ = 0;
  // Only a stream that feeds (nearly) every tick has a phase to align to.
  if (n < kWindow * 3 / 4) return 0;

  // Circular mean of the waits, then each wait relative to it.
  const double k = 2.0 * std::numbers::pi / static_cast<double>(period_ns_);
  double c = 0.0;
  double s = 0.0;
  for (int i = 0; i < n; ++i) {
    c += std::cos(k * static_cast<double>(waits_[static_cast<size_t>(i)]));
    s += std::sin(k * static_cast<double>(waits_[static_cast<size_t>(i)]));
  }
  const auto mean = static_cast<int64_t>(std::atan2(s, c) / k);
  for (int i = 0; i < n; ++i) {
    waits_[static_cast<size_t>(i)] = wrap(waits_[static_cast<size_t>(i)] - mean, period_ns_);
  }
  const auto p10_it = waits_.begin() + n / 10;
  std::nth_element(waits_.begin(), p10_it, waits_.begin() + n);
  const int64_t p10 = mean + *p10_it;
  last_p10_ns_ = p10;

  // Move the tick so the early arrivals wait `margin`; a positive error means we tick too late.
  const int64_t error = wrap(p10 - margin_ns_, period_ns_);
  const int64_t deadband = period_ns_ / 50;
  if (std::abs(error) <= deadband) return 0;
  const int64_t max_step = period_ns_ / 5;
  const int64_t shift = std::clamp<int64_t>(-(error * 7) / 10, -max_step, max_step);
  total_shift_ns_ += shift;
  ++corrections_;
  return shift;
}

}  // namespace tele
