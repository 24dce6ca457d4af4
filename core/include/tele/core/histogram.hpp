// Fixed-bucket, log-linear latency histogram (HdrHistogram-style) for real-time threads.
//
// One thread records (record() is real-time safe: no allocation, no lock, a few relaxed atomic
// stores); any thread may take a snapshot() at any time to compute percentiles. Values are
// integers in the caller's unit (tele records ns). Buckets are exact below 128 and then 128 per
// power of two, so a reported percentile is within 0.4 % of the true value.
//
//   tele::Histogram h;                  // allocate at configure time
//   h.record(delay_ns);                 // on the loop
//   auto s = h.snapshot();              // elsewhere
//   double p99_ms = s.percentile(99) / 1e6;
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <vector>

namespace tele {

struct HistogramSnapshot {
  std::vector<uint64_t> counts;  // per bucket
  uint64_t count = 0;
  uint64_t underflow = 0;  // negative values, recorded as 0
  uint64_t overflow = 0;   // values beyond the range, recorded in the last bucket
  int64_t min = 0;
  int64_t max = 0;
  double sum = 0.0;

  // Value at percentile q (0..100): the midpoint of the bucket holding it, clamped to [min, max].
  // 0 when empty.
  [[nodiscard]] double percentile(double q) const;
  [[nodiscard]] double mean() const { return count ? sum / static_cast<double>(count) : 0.0; }
  // The samples recorded after `earlier` was taken (min and max then come from the buckets).
  [[nodiscard]] HistogramSnapshot since(const HistogramSnapshot& earlier) const;
};

class Histogram {
 public:
  static constexpr int kSubBits = 7;
  static constexpr int64_t kSub = int64_t{1} << kSubBits;
  static constexpr int kMaxExponent = 47;  // values up to 2^48 (about 78 hours in ns)
  static constexpr int kBuckets = static_cast<int>(kSub + (kMaxExponent - kSubBits + 1) * kSub);

  Histogram() = default;
  Histogram(const Histogram&) = delete;
  Histogram& operator=(const Histogram&) = delete;

  // Records one value. Single writer. Real-time safe.
  void record(int64_t value) noexcept;
  // Copies the current state. Any thread; allocates.
  [[nodiscard]] HistogramSnapshot snapshot() const;
  // Clears all counts. Only while no thread records.
  void reset() noexcept;

  static int bucketIndex(int64_t value) noexcept;
  static int64_t bucketLower(int index) noexcept;
  static int64_t bucketWidth(int index) noexcept;

 private:
  std::array<std::atomic<uint64_t>, kBuckets> counts_{};
  std::atomic<uint64_t> count_{0};
  std::atomic<uint64_t> underflow_{0};
  std::atomic<uint64_t> overflow_{0};
  std::atomic<int64_t> min_{INT64_MAX};
  std::atomic<int64_t> max_{INT64_MIN};
  std::atomic<double> sum_{0.0};
};

}  // namespace tele
