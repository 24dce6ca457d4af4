#include <doctest/doctest.h>
#include <unistd.h>

#include <sched.h>
#include "wait_for.hpp"

#include <atomic>
#include <chrono>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/realtime.hpp"

// These tests never assert how late a tick is: on a shared 2-core machine any tick can be late by
// any amount. They assert what the loop guarantees whatever the load: wake >= deadline,
// consecutive indices, deadlines on the period grid (shifted by the returned phase), and a lower
// bound on the deadlines a long tick misses.

namespace {

using tele::PeriodicThread;
using tele::RealtimeConfig;
using tele::TickInfo;

using tele::test::waitFor;

// Tick records kept in storage allocated before the loop starts; read after stop().
struct Recorder {
  explicit Recorder(size_t capacity) : ticks(capacity) {}
  void add(const TickInfo& t) noexcept {
    const size_t i = count.load(std::memory_order_relaxed);
    if (i < ticks.size()) {
      ticks[i] = t;
      count.store(i + 1, std::memory_order_release);
    }
  }
  [[nodiscard]] size_t size() const noexcept { return count.load(std::memory_order_acquire); }

  std::vector<TickInfo> ticks;
  std::atomic<size_t> count{0};
};

RealtimeConfig plainConfig(const char* name) {
  RealtimeConfig cfg;
  cfg.name = name;
  cfg.priority = 0;  // SCHED_OTHER: tests must not starve a shared machine
  return cfg;
}

// The first CPU this process may run on (so an affinity request to it is always granted).
int allowedCpu() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return 0;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &set)) return c;
  }
  return 0;
}

}  // namespace

TEST_CASE("periodic thread: ticks happen with consecutive indices on the period grid") {
  constexpr int64_t kPeriodNs = tele::kNsPerMs;
  Recorder rec(100'000);
  PeriodicThread loop(plainConfig("test-grid"), kPeriodNs, [&](const TickInfo& t) noexcept {
    rec.add(t);
    return int64_t{0};
  });
  CHECK(loop.periodNs() == kPeriodNs);
  CHECK(loop.ticks() == 0);
  loop.start();
  REQUIRE(waitFor([&] { return loop.ticks() >= 50; }));
  loop.stop();
  loop.stop();  // idempotent

  const size_t n = rec.size();
  REQUIRE(n >= 50);
  CHECK(n == loop.ticks());
  // Every iteration records its wake latency before its tick.
  CHECK(loop.wakeLatencyNs().snapshot().count == n);
  CHECK(loop.wakeLatencyNs().snapshot().underflow == 0);

  uint64_t skipped = 0;
  bool indices_ok = true;
  bool wake_ok = true;
  bool grid_ok = true;
  for (size_t i = 0; i < n; ++i) {
    const TickInfo& t = rec.ticks[i];
    indices_ok = indices_ok && t.index == i;
    wake_ok = wake_ok && t.wake_ns >= t.deadline_ns;  // absolute sleep never wakes early
    if (i > 0) {
      const int64_t step = t.deadline_ns - rec.ticks[i - 1].deadline_ns;
      grid_ok = grid_ok && step >= kPeriodNs && step % kPeriodNs == 0;
      skipped += static_cast<uint64_t>(step / kPeriodNs - 1);
    }
  }
  CHECK(indices_ok);
  CHECK(wake_ok);
  CHECK(grid_ok);
  // Skipped deadlines are missed deadlines (the last iteration may have missed more).
  CHECK(loop.missedDeadlines() >= skipped);
}

TEST_CASE("periodic thread: the phase shift returned by a tick moves the later deadlines") {
  constexpr int64_t kPeriodNs = 2 * tele::kNsPerMs;
  constexpr int64_t kShiftANs = 700 * tele::kNsPerUs;
  constexpr int64_t kShiftBNs = -300 * tele::kNsPerUs;
  constexpr uint64_t kShiftAt = 3;
  constexpr uint64_t kShiftBackAt = 6;
  auto shiftOf = [](uint64_t index) {
    return index == kShiftAt ? kShiftANs : index == kShiftBackAt ? kShiftBNs : int64_t{0};
  };
  Recorder rec(100'000);
  PeriodicThread loop(plainConfig("test-phase"), kPeriodNs, [&](const TickInfo& t) noexcept {
    rec.add(t);
    return shiftOf(t.index);
  });
  loop.start();
  REQUIRE(waitFor([&] { return loop.ticks() >= 12; }));
  loop.stop();

  const size_t n = rec.size();
  REQUIRE(n >= 12);
  const int64_t d0 = rec.ticks[0].deadline_ns;
  for (size_t i = 1; i < n; ++i) {
    const TickInfo& prev = rec.ticks[i - 1];
    const TickInfo& t = rec.ticks[i];
    CAPTURE(i);
    // One period plus the shift, plus whole periods for deadlines skipped under load.
    const int64_t rest = t.deadline_ns - prev.deadline_ns - shiftOf(prev.index);
    CHECK(rest >= kPeriodNs);
    CHECK(rest % kPeriodNs == 0);
    // The phase relative to the first deadline is the sum of the shifts so far.
    int64_t phase = 0;
    for (uint64_t k = 0; k < t.index; ++k) phase += shiftOf(k);
    CHECK((t.deadline_ns - d0 - phase) % kPeriodNs == 0);
  }
}

TEST_CASE("periodic thread: a tick that overruns misses deadlines, and they are counted") {
  constexpr int64_t kPeriodNs = tele::kNsPerMs;
  constexpr uint64_t kSlowTick = 2;
  Recorder rec(100'000);
  PeriodicThread loop(plainConfig("test-overrun"), kPeriodNs, [&](const TickInfo& t) noexcept {
    rec.add(t);
    if (t.index == kSlowTick) {
      // 5.5 periods past the deadline: the next 5 deadlines (at least) are already gone.
      std::this_thread::sleep_for(std::chrono::nanoseconds(11 * kPeriodNs / 2));
    }
    return int64_t{0};
  });
  loop.start();
  REQUIRE(waitFor([&] { return loop.ticks() >= kSlowTick + 3; }));
  loop.stop();

  CHECK(loop.missedDeadlines() >= 5);
  const size_t n = rec.size();
  REQUIRE(n > kSlowTick + 1);
  const int64_t step = rec.ticks[kSlowTick + 1].deadline_ns - rec.ticks[kSlowTick].deadline_ns;
  // Skipped, not caught up: the tick after the slow one is at least 6 periods later, on the grid.
  CHECK(step >= 6 * kPeriodNs);
  CHECK(step % kPeriodNs == 0);
  CHECK(rec.ticks[kSlowTick + 1].index == kSlowTick + 1);
  CHECK(rec.ticks[kSlowTick + 1].deadline_ns > rec.ticks[kSlowTick].wake_ns + 5 * kPeriodNs);
}

TEST_CASE("periodic thread: the tick runs inside a real-time section") {
  std::atomic<int> inside{-1};
  PeriodicThread loop(plainConfig("test-section"), tele::kNsPerMs, [&](const TickInfo&) noexcept {
    inside.store(tele::inRealtimeSection() ? 1 : 0);
    return int64_t{0};
  });
  CHECK_FALSE(tele::inRealtimeSection());
  loop.start();
  REQUIRE(waitFor([&] { return loop.ticks() >= 1; }));
  loop.stop();
  CHECK(inside.load() == 1);
  CHECK_FALSE(tele::inRealtimeSection());
}

TEST_CASE("periodic thread: enforce=true with an impossible request throws from start()") {
  RealtimeConfig cfg = plainConfig("test-enforce");
  cfg.enforce = true;
  SUBCASE("affinity to a CPU that does not exist") {
    cfg.cpus = {CPU_SETSIZE - 1};
  }
  SUBCASE("SCHED_FIFO priority out of range (refused even for root)") {
    cfg.priority = 100;
  }

  std::atomic<uint64_t> ticks{0};
  PeriodicThread loop(cfg, tele::kNsPerMs, [&](const TickInfo&) noexcept {
    ticks.fetch_add(1);
    return int64_t{0};
  });
  CHECK_THROWS_AS(loop.start(), tele::RealtimeError);
  CHECK(ticks.load() == 0);
  CHECK(loop.ticks() == 0);
  // A second attempt fails the same way, and stop() after a failed start is harmless.
  CHECK_THROWS_AS(loop.start(), tele::RealtimeError);
  loop.stop();
}

TEST_CASE("periodic thread: without enforce a refused request is reported and the loop runs") {
  RealtimeConfig cfg = plainConfig("test-lenient");
  cfg.cpus = {CPU_SETSIZE - 1};
  PeriodicThread loop(cfg, tele::kNsPerMs, [](const TickInfo&) noexcept { return int64_t{0}; });
  loop.start();
  CHECK_FALSE(loop.outcome().affinity);
  CHECK_FALSE(loop.outcome().fifo);
  CHECK(loop.outcome().warning.find("affinity") != std::string::npos);
  CHECK(waitFor([&] { return loop.ticks() >= 3; }));
  loop.stop();
}

TEST_CASE("periodic thread: a granted affinity request is reported") {
  RealtimeConfig cfg = plainConfig("test-affinity");
  cfg.cpus = {allowedCpu()};
  PeriodicThread loop(cfg, tele::kNsPerMs, [](const TickInfo&) noexcept { return int64_t{0}; });
  loop.start();
  CHECK(loop.outcome().affinity);
  CHECK(loop.outcome().warning.empty());
  CHECK(waitFor([&] { return loop.ticks() >= 1; }));
  // The destructor stops a running loop.
}

TEST_CASE("parseCpuList") {
  using tele::parseCpuList;
  using V = std::vector<int>;
  CHECK(parseCpuList("", "cpus").empty());
  CHECK(parseCpuList("0", "cpus") == V{0});
  CHECK(parseCpuList("3", "cpus") == V{3});
  CHECK(parseCpuList("0,1", "cpus") == V{0, 1});
  CHECK(parseCpuList("0-3", "cpus") == V{0, 1, 2, 3});
  CHECK(parseCpuList("1,4-6,9", "cpus") == V{1, 4, 5, 6, 9});
  CHECK(parseCpuList("2-2", "cpus") == V{2});
  CHECK(parseCpuList(std::to_string(CPU_SETSIZE - 1), "cpus") == V{CPU_SETSIZE - 1});

  const std::string too_big = std::to_string(CPU_SETSIZE);
  for (const std::string& bad :
       {std::string("a"), std::string("-1"), std::string("1-"), std::string("-"),
        std::string("3-1"), std::string("0,,1"), std::string(",1"), std::string("1-2-3"),
        std::string("1 2"), std::string("1x"), std::string("0-a"), std::string("1.5"),
        std::string("99999999999"), too_big, "0-" + too_big}) {
    CAPTURE(bad);
    CHECK_THROWS_AS(parseCpuList(bad, "cpus"), tele::ConfigError);
  }
  // The message names what was being parsed.
  try {
    (void)parseCpuList("x", "haptic.cpus");
    FAIL("no exception");
  } catch (const tele::ConfigError& e) {
    CHECK(std::string(e.what()).find("haptic.cpus") != std::string::npos);
  }
}

TEST_CASE("a CPU latency request is held while it lives, or refused without stopping us") {
  tele::CpuLatencyRequest req(0, false);
  if (access("/dev/cpu_dma_latency", W_OK) == 0) {
    CHECK(req.active());
  } else {
    CHECK_FALSE(req.active());
  }
}
