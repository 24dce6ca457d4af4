#include "tele/engine/phase_aligner.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <climits>
#include <random>
#include <vector>

using tele::PhaseAligner;

namespace {

constexpr int64_t kPeriod = 1'000'000;
constexpr int64_t kMargin = 100'000;
constexpr int64_t kDelay = 5'000'000;

// A 1 kHz stream through the link emulator's jitter: each sample sensed every period, delayed
// kDelay plus a Gaussian of `sigma_ns` truncated at 3 sigma, order kept (a sample never passes
// the one before it). Arrival times, sensing at i * kPeriod.
std::vector<int64_t> arrivals(int count, double sigma_ns, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<int64_t> a(static_cast<size_t>(count));
  int64_t last = 0;
  for (int i = 0; i < count; ++i) {
    const double j = sigma_ns > 0 ? sigma_ns * std::clamp(gauss(rng), -3.0, 3.0) : 0.0;
    last = std::max(last, i * kPeriod + kDelay + static_cast<int64_t>(j));
    a[static_cast<size_t>(i)] = last;
  }
  return a;
}

// Arrivals kDelay after sensing, and a share `late` of them `extra` later, order kept.
std::vector<int64_t> twoLevel(int count, double late, int64_t extra, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution is_late(late);
  std::vector<int64_t> a(static_cast<size_t>(count));
  int64_t last = 0;
  for (int i = 0; i < count; ++i) {
    last = std::max(last, i * kPeriod + kDelay + (is_late(rng) ? extra : 0));
    a[static_cast<size_t>(i)] = last;
  }
  return a;
}

struct Run {
  std::vector<int64_t> delay;  // sensing to the tick that took the sample, after warm-up
  double quantile(double q) const {
    std::vector<int64_t> d = delay;
    const auto k = static_cast<size_t>(q * static_cast<double>(d.size() - 1));
    std::nth_element(d.begin(), d.begin() + static_cast<long>(k), d.end());
    return static_cast<double>(d[k]);
  }
};

// Ticks every period starting at `start_phase`, shifted by the aligner; a sample is taken by the
// first tick at or after its arrival. Delays recorded once `warmup` samples have gone.
Run simulate(PhaseAligner& a, const std::vector<int64_t>& arrive, int64_t start_phase,
             size_t warmup) {
  Run r;
  int64_t deadline = kDelay + start_phase;
  size_t next = 0;
  while (next < arrive.size()) {
    while (next < arrive.size() && arrive[next] <= deadline) {
      const int64_t sensed = static_cast<int64_t>(next) * kPeriod;
      a.taken(deadline, arrive[next], sensed);
      if (next >= warmup) r.delay.push_back(deadline - sensed);
      ++next;
    }
    deadline += kPeriod + a.onTick();
  }
  return r;
}

// The single-thread loop's reference: a tick whose phase is arbitrary (there it cannot see the
// arrivals), the delays pooled over phases spread across the period.
Run anyPhase(const std::vector<int64_t>& arrive) {
  Run pooled;
  for (int64_t phase = 0; phase < kPeriod; phase += kPeriod / 20) {
    PhaseAligner off(kPeriod, kMargin, false);
    const Run r = simulate(off, arrive, phase, 0);
    pooled.delay.insert(pooled.delay.end(), r.delay.begin(), r.delay.end());
  }
  return pooled;
}

}  // namespace

TEST_CASE("a steady stream: the tick moves to a margin after the samples, from any phase") {
  const auto arrive = arrivals(8000, 0.0, 1);
  for (int64_t phase : {10'000, 250'000, 500'000, 750'000, 990'000}) {
    PhaseAligner a(kPeriod, kMargin, true);
    const Run r = simulate(a, arrive, phase, 4000);
    INFO("start phase " << phase);
    CHECK(r.quantile(0.5) - kDelay == doctest::Approx(kMargin).epsilon(0.25));
    CHECK(r.quantile(0.99) - kDelay == doctest::Approx(kMargin).epsilon(0.25));
    CHECK(a.corrections() > 0);
  }
}

TEST_CASE("a little jitter: the tick serves the 99th percentile, the median waits a little more") {
  // A 30 us jitter: serving the tail costs the median 2.3 sigma, well under half a period.
  const auto arrive = arrivals(8000, 30'000.0, 2);
  PhaseAligner a(kPeriod, kMargin, true);
  const Run r = simulate(a, arrive, 400'000, 4000);
  CHECK(r.quantile(0.99) - kDelay < kMargin + 3 * 30'000 + kPeriod / 50);
  CHECK(r.quantile(0.5) - kDelay < kMargin + 3 * 30'000 + kPeriod / 50);
  CHECK(r.quantile(0.5) - kDelay > kMargin);
  CHECK(a.spreadNs() == doctest::Approx(2.33 * 30'000).epsilon(0.3));
}

TEST_CASE("the tail is served while the spread's remainder is under half a period") {
  // 3 % of the samples 1.35 ms late: a tick a margin after them makes the median wait 0.35 ms,
  // one after the median would make the tail wait 0.65 ms; at 1.65 ms late it is the other way.
  constexpr int64_t kTolerance = kPeriod / 50 + 10'000;
  SUBCASE("remainder 0.35 of a period: after the tail") {
    const auto arrive = twoLevel(8000, 0.03, 1'350'000, 8);
    PhaseAligner a(kPeriod, kMargin, true);
    const Run r = simulate(a, arrive, 700'000, 4000);
    CHECK(std::abs(a.spreadNs() - 1'350'000) <= 2'000);  // over a median within a step
    CHECK(std::abs(r.quantile(0.99) - (kDelay + 1'350'000 + kMargin)) < kTolerance);
    CHECK(std::abs(r.quantile(0.5) - (kDelay + 350'000 + kMargin)) < kTolerance);
  }
  SUBCASE("remainder 0.65 of a period: after the median") {
    const auto arrive = twoLevel(8000, 0.03, 1'650'000, 9);
    PhaseAligner a(kPeriod, kMargin, true);
    const Run r = simulate(a, arrive, 700'000, 4000);
    CHECK(std::abs(a.spreadNs() - 1'650'000) <= 2'000);
    CHECK(std::abs(r.quantile(0.5) - (kDelay + kMargin)) < kTolerance);
    CHECK(std::abs(r.quantile(0.99) - (kDelay + 2 * kPeriod + kMargin)) < kTolerance);
  }
}

TEST_CASE("jitter wider than the period: the median earlier than at an arbitrary phase") {
  // The default profile's 0.5 ms and a 2 ms jitter, order kept: the arrivals spread over more
  // than a period. Whatever phase the ticks take, each quantile's delay is its network delay
  // rounded up to a tick; the aligner puts a tick a margin after the median or after the 99th
  // percentile, whichever makes the other wait less; an arbitrary phase waits half a period on
  // average.
  for (double sigma : {500'000.0, 2'000'000.0}) {
    for (uint64_t seed : {3, 4, 5}) {
      CAPTURE(sigma);
      CAPTURE(seed);
      const auto arrive = arrivals(12000, sigma, seed);
      PhaseAligner a(kPeriod, kMargin, true);
      const Run aligned = simulate(a, arrive, 0, 4000);
      const Run any = anyPhase(arrive);
      MESSAGE("sigma " << sigma / 1e6 << " ms: p50 aligned " << aligned.quantile(0.5) / 1e6
                       << " any phase " << any.quantile(0.5) / 1e6 << "; p99 aligned "
                       << aligned.quantile(0.99) / 1e6 << " any phase "
                       << any.quantile(0.99) / 1e6);
      CHECK(aligned.quantile(0.5) <= any.quantile(0.5));
      CHECK(aligned.quantile(0.99) <= any.quantile(0.99) + kMargin);
      CHECK(a.corrections() > 0);
    }
  }
}

TEST_CASE("disabled, or fed by a sparse stream, it never shifts") {
  const auto arrive = arrivals(4000, 0.0, 6);
  PhaseAligner off(kPeriod, kMargin, false);
  const Run r = simulate(off, arrive, 500'000, 0);
  CHECK(r.quantile(0.5) - kDelay == doctest::Approx(500'000));
  CHECK(off.corrections() == 0);
  PhaseAligner sparse(kPeriod, kMargin, true);
  for (int i = 0; i < 5000; ++i) {
    if (i % 2 == 0) sparse.taken(i * kPeriod, i * kPeriod - 300'000, i * kPeriod - 5'300'000);
    CHECK(sparse.onTick() == 0);
  }
  CHECK(sparse.corrections() == 0);
}

TEST_CASE("a sender restarted on another clock: the estimates start over and realign") {
  // The same stream, then its sensing times 123.4 ms later on the sender's new clock.
  const auto arrive = arrivals(12000, 0.0, 7);
  PhaseAligner a(kPeriod, kMargin, true);
  int64_t deadline = kDelay + 600'000;
  size_t next = 0;
  std::vector<int64_t> late;
  while (next < arrive.size()) {
    while (next < arrive.size() && arrive[next] <= deadline) {
      const int64_t sensed =
          static_cast<int64_t>(next) * kPeriod - (next >= 6000 ? 123'400'000 : 0);
      a.taken(deadline, arrive[next], sensed);
      if (next >= 10000) late.push_back(deadline - arrive[next]);
      ++next;
    }
    deadline += kPeriod + a.onTick();
  }
  CHECK(a.restarts() == 1);
  std::nth_element(late.begin(), late.begin() + static_cast<long>(late.size() / 2), late.end());
  CHECK(late[late.size() / 2] == doctest::Approx(kMargin).epsilon(0.3));
}

TEST_CASE("no phase to hold: a stream at another rate, or timestamps that overflow") {
  // 800 Hz against 1 kHz ticks: the ticks' phase against the sensing instants is spread evenly.
  PhaseAligner other(kPeriod, kMargin, true);
  for (int i = 0; i < 20000; ++i) {
    const int64_t deadline = i * kPeriod;
    if (i % 5 != 4) other.taken(deadline, deadline - 200'000, int64_t{i - i / 5} * 1'250'000);
    CHECK(other.onTick() == 0);
  }
  CHECK(other.corrections() == 0);
  // Sensing times off the wire whose differences overflow are no samples.
  PhaseAligner hostile(kPeriod, kMargin, true);
  for (int i = 0; i < 2000; ++i) {
    hostile.taken(i * kPeriod, i * kPeriod, INT64_MIN + i);
    CHECK(hostile.onTick() == 0);
  }
  CHECK(hostile.corrections() == 0);
}
