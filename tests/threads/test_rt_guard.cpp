#include <doctest/doctest.h>
#include <malloc.h>
#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "rt_guard.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/histogram.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/rt_log.hpp"
#include "tele/threads/spsc_ring.hpp"
#include "wait_for.hpp"

namespace {

using tele::test::rtGuardActive;
using tele::test::rtGuardCounts;
using tele::test::rtGuardReset;
using tele::test::RtSection;

// Keeps the compiler from eliding an allocation whose result is unused.
inline void escape(void* p) {
  asm volatile("" : : "g"(p) : "memory");
}

using tele::test::waitFor;

struct Link {
  uint64_t index = 0;
  int64_t deadline_ns = 0;
  double value = 0.0;
};

}  // namespace

TEST_CASE("rt guard: status") {
  // Always runs, so a sanitizer build says in its log why the guard tests were skipped.
  MESSAGE(std::string(tele::test::rtGuardStatus()));
  CHECK(rtGuardActive() == tele::test::kRtGuardCompiled);
}

TEST_CASE("rt guard: allocations inside a section are caught, outside ignored" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the interposers; compiled out under ASan/TSan")) {
  REQUIRE(rtGuardActive());

  SUBCASE("outside a section nothing counts") {
    rtGuardReset();
    void* p = std::malloc(64);
    escape(p);
    std::free(p);
    auto* q = new int(5);
    escape(q);
    delete q;
    std::vector<int> v(100, 1);
    escape(v.data());
    std::mutex m;
    m.lock();
    m.unlock();
    CHECK(rtGuardCounts().total() == 0);
  }

  SUBCASE("malloc") {
    rtGuardReset();
    void* p = nullptr;
    {
      RtSection s;
      p = std::malloc(64);
      escape(p);
    }
    CHECK(rtGuardCounts().alloc == 1);
    std::free(p);  // outside: not counted
    CHECK(rtGuardCounts().dealloc == 0);
    CHECK(rtGuardCounts().total() == 1);
  }

  SUBCASE("operator new and delete") {
    rtGuardReset();
    int* q = nullptr;
    {
      RtSection s;
      q = new int(7);
      escape(q);
    }
    CHECK(rtGuardCounts().alloc == 1);
    {
      RtSection s;
      delete q;
    }
    CHECK(rtGuardCounts().dealloc == 1);
    CHECK(rtGuardCounts().total() == 2);
  }

  SUBCASE("a growing vector") {
    std::vector<int> v;
    rtGuardReset();
    {
      RtSection s;
      v.push_back(1);
    }
    CHECK(rtGuardCounts().alloc >= 1);
  }

  SUBCASE("the rest of the allocation family") {
    void* blocks[6] = {};
    rtGuardReset();
    {
      RtSection s;
      blocks[0] = std::calloc(4, 16);
      blocks[1] = std::realloc(nullptr, 32);
      blocks[2] = std::aligned_alloc(64, 128);
      if (posix_memalign(&blocks[3], 64, 128) != 0) blocks[3] = nullptr;
      blocks[4] = memalign(64, 128);
      blocks[5] = ::operator new (256, std::align_val_t{128});
      for (void* b : blocks) escape(b);
    }
    CHECK(rtGuardCounts().alloc >= 6);
    for (int i = 0; i < 5; ++i) std::free(blocks[i]);
    ::operator delete (blocks[5], std::align_val_t{128});
    CHECK(rtGuardCounts().dealloc == 0);
  }

  SUBCASE("free(nullptr) is not a violation") {
    rtGuardReset();
    {
      RtSection s;
      std::free(nullptr);
      delete static_cast<int*>(nullptr);
    }
    CHECK(rtGuardCounts().total() == 0);
  }
}

TEST_CASE("rt guard: locks inside a section are caught, outside ignored" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the interposers; compiled out under ASan/TSan")) {
  REQUIRE(rtGuardActive());
  std::mutex m;
  rtGuardReset();
  m.lock();
  m.unlock();
  CHECK(rtGuardCounts().lock == 0);
  {
    RtSection s;
    m.lock();
    m.unlock();
  }
  CHECK(rtGuardCounts().lock == 1);
  {
    RtSection s;
    if (m.try_lock()) m.unlock();
  }
  CHECK(rtGuardCounts().lock == 2);
  CHECK(rtGuardCounts().total() == 2);

  // A condition-variable wait is a lock plus a wait.
  std::condition_variable cv;
  rtGuardReset();
  {
    RtSection s;
    std::unique_lock l(m);
    cv.wait_for(l, std::chrono::microseconds(10));
  }
  CHECK(rtGuardCounts().lock >= 1);
  CHECK(rtGuardCounts().wait == 1);

  // A section is per thread: another thread's locks do not count.
  rtGuardReset();
  {
    RtSection s;
    std::thread other([&] {
      m.lock();
      m.unlock();
    });
    other.join();
  }
  // (std::thread itself allocates and joins inside this section, so look at locks only.)
  CHECK(rtGuardCounts().lock == 0);
}

TEST_CASE("rt guard: a PeriodicThread using ring, mailbox, histogram and RtLog is clean") {
  constexpr uint64_t kTicks = 300;
  // Whatever the drain formats goes nowhere; the default logger is restored at the end.
  const auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>(
      "rt-guard-test", std::make_shared<spdlog::sinks::null_sink_mt>()));

  // Everything the tick touches is allocated here, before the loop starts.
  tele::SpscRing<Link> ring(64);
  tele::Mailbox<Link> mailbox;
  auto histogram = std::make_unique<tele::Histogram>();
  tele::RtLog log(256);
  tele::RtLogDrain drain;
  drain.add(log);
  drain.start();

  std::atomic<bool> consuming{true};
  std::atomic<uint64_t> consumed{0};
  std::thread consumer([&] {
    Link l;
    while (consuming.load()) {
      while (ring.tryPop(l)) consumed.fetch_add(1, std::memory_order_relaxed);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    while (ring.tryPop(l)) consumed.fetch_add(1, std::memory_order_relaxed);
  });

  std::atomic<uint64_t> pushed{0};
  std::atomic<uint64_t> outside_section{0};
  tele::RealtimeConfig cfg;
  cfg.name = "test-rt-guard";
  tele::PeriodicThread loop(cfg, tele::kNsPerMs, [&](const tele::TickInfo& t) noexcept {
    if (!tele::inRealtimeSection()) outside_section.fetch_add(1, std::memory_order_relaxed);
    const Link l{t.index, t.deadline_ns, static_cast<double>(t.wake_ns - t.deadline_ns)};
    if (ring.tryPush(l)) pushed.fetch_add(1, std::memory_order_relaxed);
    mailbox.write(l);
    Link back;
    if (mailbox.read(back) && back.index != t.index) {
      outside_section.fetch_add(1000, std::memory_order_relaxed);  // cannot happen: one writer
    }
    histogram->record(t.wake_ns - t.deadline_ns);
    if (t.index % 50 == 0) log.info("tick {} woke {} ns late", t.index, l.value);
    return int64_t{0};
  });

  loop.start();
  rtGuardReset();  // from here on only the ticks are inside a section
  const bool ran = waitFor([&] { return loop.ticks() >= kTicks; });
  loop.stop();
  const auto counts = rtGuardCounts();
  consuming.store(false);
  consumer.join();
  drain.stop();
  spdlog::set_default_logger(previous);

  REQUIRE(ran);
  const uint64_t ticks = loop.ticks();
  CHECK(outside_section.load() == 0);
  CHECK(histogram->snapshot().count == ticks);
  CHECK(consumed.load() == pushed.load());
  CHECK(mailbox.version() == ticks);
  CHECK(log.dropped() == 0);

  if (!rtGuardActive()) {
    MESSAGE("violation counts not checked: " << std::string(tele::test::rtGuardStatus()));
    return;
  }
  CAPTURE(counts.alloc);
  CAPTURE(counts.dealloc);
  CAPTURE(counts.lock);
  CAPTURE(counts.wait);
  CAPTURE(counts.io);
  CHECK(counts.total() == 0);
}
