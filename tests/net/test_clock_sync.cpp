#include <doctest/doctest.h>

#include <climits>
#include <random>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/net/clock_sync.hpp"

using namespace tele;
using tele::net::ClockSync;

TEST_CASE("a known offset is recovered through symmetric jittered delays") {
  const int64_t offset = msToNs(123.456);  // slave clock minus master clock
  std::mt19937_64 rng(7);
  std::normal_distribution<double> jitter(0.0, 0.5);
  ClockSync sync;
  int64_t t_master = sToNs(1000.0);
  for (int i = 0; i < 50; ++i) {
    const int64_t t1 = t_master;
    const int64_t up = msToNs(5.0 + std::abs(jitter(rng)));
    const int64_t t2 = t1 + up + offset;
    const int64_t t3 = t2 + 20'000;  // slave turnaround 20 us
    const int64_t down = msToNs(5.0 + std::abs(jitter(rng)));
    const int64_t t4 = t3 - offset + down;
    REQUIRE(sync.addSample(t1, t2, t3, t4));
    t_master += msToNs(100.0);
  }
  const auto& e = sync.estimate();
  CHECK(e.valid);
  // The median of the faster half: a single exchange is off by up to a jitter sigma, the
  // estimate by a small fraction of it.
  CHECK(std::abs(nsToMs(e.offset_ns - offset)) < 0.15);
  CHECK(nsToMs(e.rtt_ns) == doctest::Approx(10.0).epsilon(0.05));
}

TEST_CASE("an asymmetric path biases the offset by half the asymmetry, as NTP does") {
  ClockSync sync;
  const int64_t offset = -msToNs(40.0);
  const int64_t t1 = sToNs(5.0);
  const int64_t t2 = t1 + msToNs(8.0) + offset;
  const int64_t t3 = t2;
  const int64_t t4 = t3 - offset + msToNs(2.0);
  REQUIRE(sync.addSample(t1, t2, t3, t4));
  CHECK(nsToMs(sync.estimate().offset_ns - offset) == doctest::Approx(3.0));
  CHECK(nsToMs(sync.estimate().rtt_ns) == doctest::Approx(10.0));
}

TEST_CASE("exchanges delayed by queueing do not bias the estimate") {
  ClockSync sync;
  const int64_t offset = msToNs(7.0);
  for (int i = 0; i < ClockSync::kWindow; ++i) {
    const int64_t t1 = sToNs(1.0) + i * msToNs(100);
    // Every third exchange waits 30 ms in a queue on the way up.
    const int64_t up = msToNs(5.0) + (i % 3 == 0 ? msToNs(30.0) : 0);
    const int64_t t2 = t1 + up + offset;
    REQUIRE(sync.addSample(t1, t2, t2, t2 - offset + msToNs(5.0)));
  }
  CHECK(sync.estimate().offset_ns == offset);
  CHECK(nsToMs(sync.estimate().rtt_ns) == doctest::Approx(10.0));
}

TEST_CASE("the faster exchange of a short window wins") {
  ClockSync sync;
  const int64_t t = sToNs(1.0);
  // A queued exchange (20 ms up) then a clean one (1 ms each way); offset 0.
  REQUIRE(sync.addSample(t, t + msToNs(20), t + msToNs(20), t + msToNs(21)));
  REQUIRE(sync.addSample(t + msToNs(100), t + msToNs(101), t + msToNs(101), t + msToNs(102)));
  CHECK(sync.estimate().offset_ns == 0);
  CHECK(sync.estimate().rtt_ns == msToNs(2));
  CHECK(sync.estimate().rtt_last_ns == msToNs(2));
  CHECK(sync.estimate().samples == 2);
}

TEST_CASE("inconsistent timestamps are refused") {
  ClockSync sync;
  CHECK_FALSE(sync.addSample(100, 50, 40, 200));  // t3 < t2
  CHECK_FALSE(sync.addSample(100, 0, 500, 200));  // turnaround longer than the round trip
  CHECK_FALSE(sync.addSample(100, 0, 0, 50));     // t4 < t1
  // Forged extremes: differences that overflow, round trips beyond 10 s.
  CHECK_FALSE(sync.addSample(-INT64_MAX, INT64_MAX - 10, INT64_MAX, -INT64_MAX + 5));
  CHECK_FALSE(sync.addSample(0, 0, 0, sToNs(11.0)));
  CHECK_FALSE(sync.addSample(0, 0, sToNs(11.0), sToNs(11.0) + 1));
  CHECK(sync.rejected() == 6);
  CHECK_FALSE(sync.estimate().valid);
}

TEST_CASE("every pong of a long round trip is matched once, at the fastest ping rate") {
  using tele::net::PingLedger;
  // A 1.5 s one-way link pinged every 10 ms: 300 pings in flight before the first pong.
  PingLedger ledger;
  std::vector<std::pair<uint32_t, int64_t>> sent;
  const int64_t period = PingLedger::kMinPeriodNs;
  for (int i = 0; i < 300; ++i) {
    const int64_t t1 = sToNs(1.0) + i * period;
    sent.emplace_back(ledger.sent(t1), t1);
  }
  CHECK(ledger.inFlight() == 300);
  for (const auto& [id, t1] : sent) CHECK(ledger.answered(id, t1));
  CHECK(ledger.inFlight() == 0);
  // A duplicate, a forged t1 and an id never sent count for nothing.
  CHECK_FALSE(ledger.answered(sent[5].first, sent[5].second));
  const uint32_t id = ledger.sent(sToNs(9.0));
  CHECK_FALSE(ledger.answered(id, sToNs(9.0) + 1));
  CHECK_FALSE(ledger.answered(id + 1, sToNs(9.0)));
  CHECK_FALSE(ledger.answered(0, 0));
  CHECK(ledger.answered(id, sToNs(9.0)));
}

TEST_CASE("a ping is matchable for the longest round trip ClockSync accepts, and no longer") {
  using tele::net::PingLedger;
  PingLedger ledger;
  const uint32_t first = ledger.sent(0);
  // kSlots - 1 more pings: the first is still remembered.
  for (size_t i = 1; i < PingLedger::kSlots; ++i) ledger.sent(static_cast<int64_t>(i));
  CHECK(ledger.inFlight() == PingLedger::kSlots);
  CHECK(ledger.answered(first, 0));
  // One lap later its slot holds a newer ping: the old answer is refused, the new one matched.
  const uint32_t lap = ledger.sent(sToNs(20.0));
  CHECK(lap % PingLedger::kSlots == first % PingLedger::kSlots);
  CHECK_FALSE(ledger.answered(first, 0));
  CHECK(ledger.answered(lap, sToNs(20.0)));
}
