#include <doctest/doctest.h>

#include <random>

#include "tele/engine/phase_aligner.hpp"

using tele::PhaseAligner;

namespace {

constexpr int64_t kPeriod = 1'000'000;

// Runs `ticks` ticks of a loop whose samples arrive at phase `arrival_phase` (plus noise); the
// sample is consumed at the first tick at or after its arrival. Returns the final mean wait.
double simulate(PhaseAligner& a, int64_t arrival_phase, int ticks, double noise_ns, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_ns);
  int64_t deadline = 10 * kPeriod;
  int64_t next_arrival = 9 * kPeriod + arrival_phase;
  double wait_sum = 0;
  int wait_n = 0;
  for (int i = 0; i < ticks; ++i) {
    bool consumed = false;
    int64_t arrival = 0;
    while (next_arrival <= deadline) {
      consumed = true;
      arrival = next_arrival;
      next_arrival += kPeriod;
    }
    const int64_t noisy = arrival + static_cast<int64_t>(noise_ns > 0 ? noise(rng) : 0.0);
    if (consumed && i > ticks - 200) {
      wait_sum += static_cast<double>(deadline - arrival);
      ++wait_n;
    }
    deadline += kPeriod + a.onTick(deadline, consumed, noisy);
  }
  return wait_n ? wait_sum / wait_n : -1;
}

}  // namespace

TEST_CASE("the tick moves to just after the samples, from any starting phase") {
  for (int64_t phase : {10'000, 250'000, 500'000, 750'000, 990'000}) {
    PhaseAligner a(kPeriod, 100'000, true);
    const double wait = simulate(a, phase, 5000, 0.0, 1);
    INFO("arrival phase " << phase);
    CHECK(wait == doctest::Approx(100'000).epsilon(0.25));
    CHECK(a.corrections() > 0);
  }
}

TEST_CASE("noisy arrivals keep the early ones at the margin") {
  PhaseAligner a(kPeriod, 100'000, true);
  const double wait = simulate(a, 400'000, 8000, 30'000.0, 2);
  // The 10th percentile waits about the margin, so the mean wait is margin + ~1.3 sigma.
  CHECK(wait > 100'000);
  CHECK(wait < 200'000);
}

TEST_CASE("disabled, or fed by a sparse stream, it never shifts") {
  PhaseAligner off(kPeriod, 100'000, false);
  CHECK(simulate(off, 500'000, 2000, 0.0, 3) == doctest::Approx(500'000));
  CHECK(off.corrections() == 0);
  PhaseAligner sparse(kPeriod, 100'000, true);
  for (int i = 0; i < 5000; ++i)
    CHECK(sparse.onTick(i * kPeriod, i % 2 == 0, i * kPeriod - 300'000) == 0);
  CHECK(sparse.corrections() == 0);
}
