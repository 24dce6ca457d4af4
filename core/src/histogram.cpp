#include "tele/core/histogram.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

#include "tele/core/counter.hpp"

namespace tele {

int Histogram::bucketIndex(int64_t value) noexcept {
  if (value < kSub) return static_cast<int>(std::max<int64_t>(value, 0));
  const int exponent = std::min(63 - std::countl_zero(static_cast<uint64_t>(value)), kMaxExponent);
  const int shift = exponent - kSubBits;
  const int64_t sub = std::min((value >> shift) - kSub, kSub - 1);
  return static_cast<int>(kSub + shift * kSub + sub);
}

int64_t Histogram::bucketLower(int index) noexcept {
  if (index < kSub) return index;
  const int shift = (index - static_cast<int>(kSub)) / static_cast<int>(kSub);
  const int64_t sub = (index - kSub) % kSub;
  return (kSub + sub) << shift;
}

int64_t Histogram::bucketWidth(int index) noexcept {
  if (index < kSub) return 1;
  return int64_t{1} << ((index - static_cast<int>(kSub)) / static_cast<int>(kSub));
}

void Histogram::record(int64_t value) noexcept {
  if (value < 0) {
    bump(underflow_);
    value = 0;
  }
  const int64_t limit = (int64_t{1} << (kMaxExponent + 1)) - 1;
  if (value > limit) {
    bump(overflow_);
    value = limit;
  }
  bump(counts_[static_cast<size_t>(bucketIndex(value))]);
  bump(count_);
  if (value < min_.load(std::memory_order_relaxed)) min_.store(value, std::memory_order_relaxed);
  if (value > max_.load(std::memory_order_relaxed)) max_.store(value, std::memory_order_relaxed);
  sum_.store(sum_.load(std::memory_order_relaxed) + static_cast<double>(value),
             std::memory_order_relaxed);
}

HistogramSnapshot Histogram::snapshot() const {
  HistogramSnapshot s;
  s.counts.resize(kBuckets);
  uint64_t total = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    s.counts[i] = counts_[i].load(std::memory_order_relaxed);
    total += s.counts[i];
  }
  // The bucket sum is the consistent count even while the writer runs.
  s.count = total;
  s.underflow = underflow_.load(std::memory_order_relaxed);
  s.overflow = overflow_.load(std::memory_order_relaxed);
  s.min = total ? min_.load(std::memory_order_relaxed) : 0;
  s.max = total ? max_.load(std::memory_order_relaxed) : 0;
  s.sum = sum_.load(std::memory_order_relaxed);
  return s;
}

void Histogram::reset() noexcept {
  for (auto& c : counts_) c.store(0, std::memory_order_relaxed);
  count_.store(0);
  underflow_.store(0);
  overflow_.store(0);
  min_.store(INT64_MAX);
  max_.store(INT64_MIN);
  sum_.store(0.0);
}

double HistogramSnapshot::percentile(double q) const {
  if (count == 0) return 0.0;
  q = std::clamp(q, 0.0, 100.0);
  // Rank of the sample at percentile q, 1-based, nearest-rank method.
  const auto rank = std::max<uint64_t>(
      1, static_cast<uint64_t>(std::ceil(q / 100.0 * static_cast<double>(count))));
  uint64_t seen = 0;
  for (size_t i = 0; i < counts.size(); ++i) {
    seen += counts[i];
    if (seen >= rank) {
      const int idx = static_cast<int>(i);
      const double mid = static_cast<double>(Histogram::bucketLower(idx)) +
                         static_cast<double>(Histogram::bucketWidth(idx) - 1) / 2.0;
      return std::clamp(mid, static_cast<double>(min), static_cast<double>(max));
    }
  }
  return static_cast<double>(max);
}

HistogramSnapshot HistogramSnapshot::since(const HistogramSnapshot& earlier) const {
  HistogramSnapshot d;
  d.counts.resize(counts.size());
  int first = -1;
  int last = -1;
  for (size_t i = 0; i < counts.size(); ++i) {
    const uint64_t before = i < earlier.counts.size() ? earlier.counts[i] : 0;
    d.counts[i] = counts[i] >= before ? counts[i] - before : 0;
    d.count += d.counts[i];
    if (d.counts[i]) {
      if (first < 0) first = static_cast<int>(i);
      last = static_cast<int>(i);
    }
  }
  d.underflow = underflow - std::min(underflow, earlier.underflow);
  d.overflow = overflow - std::min(overflow, earlier.overflow);
  d.sum = sum - earlier.sum;
  if (d.count) {
    d.min = Histogram::bucketLower(first);
    d.max = Histogram::bucketLower(last) + Histogram::bucketWidth(last) - 1;
  }
  return d;
}

}  // namespace tele
