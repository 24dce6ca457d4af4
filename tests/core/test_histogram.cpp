#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "tele/core/histogram.hpp"

namespace {

using tele::Histogram;
using tele::HistogramSnapshot;

constexpr int64_t kLimit = (int64_t{1} << (Histogram::kMaxExponent + 1)) - 1;
constexpr double kMaxRelError = 0.004;
constexpr double kPercentiles[] = {0.0,  0.1,  1.0,  10.0, 25.0,  50.0,
                                   75.0, 90.0, 99.0, 99.9, 99.99, 100.0};

// Nearest-rank percentile of sorted data, the definition HistogramSnapshot::percentile uses.
double exactPercentile(const std::vector<int64_t>& sorted, double q) {
  const auto n = static_cast<double>(sorted.size());
  const auto rank = std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q / 100.0 * n)));
  return static_cast<double>(sorted[rank - 1]);
}

void checkPercentiles(const HistogramSnapshot& s, std::vector<int64_t> values) {
  std::sort(values.begin(), values.end());
  REQUIRE(s.count == values.size());
  for (const double q : kPercentiles) {
    const double exact = exactPercentile(values, q);
    const double got = s.percentile(q);
    CAPTURE(q);
    CAPTURE(exact);
    CAPTURE(got);
    CHECK(std::abs(got - exact) <= kMaxRelError * exact);
  }
}

// Log-uniform values over [1, 1e10]: every bucket width from 1 to 2^26 gets exercised.
std::vector<int64_t> logUniform(std::mt19937_64& rng, size_t n) {
  std::uniform_real_distribution<double> exp10(0.0, 10.0);
  std::vector<int64_t> v(n);
  for (auto& x : v) x = std::max<int64_t>(1, std::llround(std::pow(10.0, exp10(rng))));
  return v;
}

// Latency-like: a tight mode around 50 µs with a long tail.
std::vector<int64_t> latencyLike(std::mt19937_64& rng, size_t n) {
  std::normal_distribution<double> mode(50'000.0, 2'000.0);
  std::exponential_distribution<double> tail(1.0 / 400'000.0);
  std::bernoulli_distribution in_tail(0.02);
  std::vector<int64_t> v(n);
  for (auto& x : v) {
    const double d = in_tail(rng) ? 50'000.0 + tail(rng) : mode(rng);
    x = std::max<int64_t>(1, std::llround(d));
  }
  return v;
}

}  // namespace

TEST_CASE("histogram: bucket index, lower bound and width agree over the whole range") {
  int64_t expected_lower = 0;
  for (int i = 0; i < Histogram::kBuckets; ++i) {
    const int64_t lower = Histogram::bucketLower(i);
    const int64_t width = Histogram::bucketWidth(i);
    CAPTURE(i);
    // Buckets tile the range without gaps or overlaps.
    REQUIRE(lower == expected_lower);
    REQUIRE(width >= 1);
    REQUIRE(Histogram::bucketIndex(lower) == i);
    REQUIRE(Histogram::bucketIndex(lower + width - 1) == i);
    if (i >= Histogram::kSub) {
      // Log-linear part: at most 1/128 of the value wide, i.e. 0.4 % error from the midpoint.
      REQUIRE(width * Histogram::kSub <= lower);
    } else {
      REQUIRE(width == 1);
    }
    expected_lower = lower + width;
  }
  // The last bucket ends exactly at the recordable limit.
  CHECK(expected_lower - 1 == kLimit);
  CHECK(Histogram::bucketIndex(kLimit) == Histogram::kBuckets - 1);
  CHECK(Histogram::bucketIndex(std::numeric_limits<int64_t>::max()) == Histogram::kBuckets - 1);
  CHECK(Histogram::bucketIndex(-1) == 0);
  CHECK(Histogram::bucketIndex(std::numeric_limits<int64_t>::min()) == 0);

  // Powers of two and their neighbours land in the bucket that contains them.
  for (int e = 0; e <= Histogram::kMaxExponent; ++e) {
    for (const int64_t v : {(int64_t{1} << e) - 1, int64_t{1} << e, (int64_t{1} << e) + 1}) {
      const int idx = Histogram::bucketIndex(v);
      CAPTURE(v);
      CHECK(Histogram::bucketLower(idx) <= v);
      CHECK(v < Histogram::bucketLower(idx) + Histogram::bucketWidth(idx));
    }
  }
}

TEST_CASE("histogram: empty") {
  auto h = std::make_unique<Histogram>();
  const auto s = h->snapshot();
  CHECK(s.count == 0);
  CHECK(s.underflow == 0);
  CHECK(s.overflow == 0);
  CHECK(s.min == 0);
  CHECK(s.max == 0);
  CHECK(s.mean() == 0.0);
  CHECK(s.percentile(50) == 0.0);
  CHECK(s.percentile(100) == 0.0);
  CHECK(s.counts.size() == static_cast<size_t>(Histogram::kBuckets));

  const HistogramSnapshot none;  // default-constructed, no buckets at all
  CHECK(none.percentile(99) == 0.0);
  CHECK(none.since(none).count == 0);
}

TEST_CASE("histogram: percentiles are within 0.4 % of the exact percentiles") {
  std::mt19937_64 rng(20240611);
  SUBCASE("log-uniform over 1 .. 1e10") {
    auto h = std::make_unique<Histogram>();
    const auto values = logUniform(rng, 200'000);
    for (const int64_t v : values) h->record(v);
    checkPercentiles(h->snapshot(), values);
  }
  SUBCASE("latency-like") {
    auto h = std::make_unique<Histogram>();
    const auto values = latencyLike(rng, 200'000);
    for (const int64_t v : values) h->record(v);
    checkPercentiles(h->snapshot(), values);
  }
  SUBCASE("small exact values") {
    auto h = std::make_unique<Histogram>();
    std::uniform_int_distribution<int64_t> small(0, 255);
    std::vector<int64_t> values(10'000);
    for (auto& v : values) v = small(rng);
    for (const int64_t v : values) h->record(v);
    const auto s = h->snapshot();
    std::sort(values.begin(), values.end());
    for (const double q : kPercentiles) CHECK(s.percentile(q) == exactPercentile(values, q));
  }
}

TEST_CASE("histogram: min, max, mean and clamping of the percentile") {
  auto h = std::make_unique<Histogram>();
  for (const int64_t v : {1'000'003, 2'000'017, 3'000'001}) h->record(v);
  const auto s = h->snapshot();
  CHECK(s.count == 3);
  CHECK(s.min == 1'000'003);
  CHECK(s.max == 3'000'001);
  CHECK(s.mean() == doctest::Approx(2'000'007.0));
  // The bucket midpoint is clamped into [min, max].
  CHECK(s.percentile(0) >= 1'000'003.0);
  CHECK(s.percentile(100) <= 3'000'001.0);
  CHECK(s.percentile(-5) == s.percentile(0));
  CHECK(s.percentile(500) == s.percentile(100));
}

TEST_CASE("histogram: underflow and overflow") {
  auto h = std::make_unique<Histogram>();
  h->record(-5);
  h->record(-1);
  h->record(int64_t{1} << 50);
  h->record(std::numeric_limits<int64_t>::max());
  h->record(kLimit);  // the largest value that is not an overflow
  const auto s = h->snapshot();
  CHECK(s.count == 5);
  CHECK(s.underflow == 2);
  CHECK(s.overflow == 2);
  // Negative values count as 0, too large ones as the limit.
  CHECK(s.counts.front() == 2);
  CHECK(s.counts.back() == 3);
  CHECK(s.min == 0);
  CHECK(s.max == kLimit);
  CHECK(s.percentile(0) == 0.0);
  CHECK(s.percentile(100) <= static_cast<double>(kLimit));
  CHECK(s.percentile(100) >= static_cast<double>(Histogram::bucketLower(Histogram::kBuckets - 1)));

  h->reset();
  const auto r = h->snapshot();
  CHECK(r.count == 0);
  CHECK(r.underflow == 0);
  CHECK(r.overflow == 0);
  CHECK(r.max == 0);
}

TEST_CASE("histogram: since() gives the samples of a window") {
  std::mt19937_64 rng(7);
  auto h = std::make_unique<Histogram>();
  const auto before = latencyLike(rng, 50'000);
  for (const int64_t v : before) h->record(v);
  h->record(-3);
  const auto s1 = h->snapshot();

  // The second window has a different distribution, so mixing them up would show.
  auto window = logUniform(rng, 50'000);
  for (auto& v : window) v += 1'000'000;
  for (const int64_t v : window) h->record(v);
  h->record(int64_t{1} << 52);
  const auto s2 = h->snapshot();

  const auto d = s2.since(s1);
  CHECK(d.underflow == 0);
  CHECK(d.overflow == 1);
  window.push_back(kLimit);  // the overflow, as recorded
  checkPercentiles(d, window);
  double sum = 0;
  for (const int64_t v : window) sum += static_cast<double>(v);
  CHECK(d.sum == doctest::Approx(sum));
  // min and max come from the bucket bounds and enclose the window.
  const auto [lo, hi] = std::minmax_element(window.begin(), window.end());
  CHECK(d.min <= *lo);
  CHECK(d.max >= *hi);
  CHECK(Histogram::bucketIndex(d.min) == Histogram::bucketIndex(*lo));
  CHECK(Histogram::bucketIndex(d.max) == Histogram::bucketIndex(*hi));

  // An empty window, and a window from the very start.
  const auto none = s2.since(s2);
  CHECK(none.count == 0);
  CHECK(none.percentile(50) == 0.0);
  const auto all = s2.since(HistogramSnapshot{});
  CHECK(all.count == s2.count);
  CHECK(all.underflow == 1);
  CHECK(all.overflow == 1);
}
