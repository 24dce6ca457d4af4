#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

#include "tele/core/clock.hpp"
#include "tele/threads/doorbell.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace {

using tele::SpscRing;

// Generous bound for the streaming test: it normally takes well under a second, but these
// machines are shared; the bound only turns a hang into a failure.
constexpr int64_t kStreamTimeoutNs = 300 * tele::kNsPerS;

struct Sample {
  uint64_t seq = 0;
  double value = 0.0;
  uint32_t flags = 0;
};

}  // namespace

TEST_CASE("spsc ring: capacity is rounded up to a power of two, at least 2") {
  CHECK(SpscRing<int>(0).capacity() == 2);
  CHECK(SpscRing<int>(1).capacity() == 2);
  CHECK(SpscRing<int>(2).capacity() == 2);
  CHECK(SpscRing<int>(3).capacity() == 4);
  CHECK(SpscRing<int>(5).capacity() == 8);
  CHECK(SpscRing<int>(1000).capacity() == 1024);
  CHECK(SpscRing<int>(1024).capacity() == 1024);
  CHECK(SpscRing<int>(1025).capacity() == 2048);
}

TEST_CASE("spsc ring: empty and full") {
  SpscRing<int> ring(4);
  int out = -1;
  CHECK(ring.emptyApprox());
  CHECK(ring.sizeApprox() == 0);
  CHECK_FALSE(ring.tryPop(out));
  CHECK(out == -1);

  for (int i = 0; i < 4; ++i) CHECK(ring.tryPush(i));
  CHECK(ring.sizeApprox() == 4);
  CHECK_FALSE(ring.tryPush(99));  // full: the element is not stored
  CHECK(ring.sizeApprox() == 4);

  CHECK(ring.tryPop(out));
  CHECK(out == 0);
  CHECK(ring.tryPush(4));  // one slot freed
  CHECK_FALSE(ring.tryPush(5));

  for (int expected = 1; expected <= 4; ++expected) {
    REQUIRE(ring.tryPop(out));
    CHECK(out == expected);
  }
  CHECK_FALSE(ring.tryPop(out));
  CHECK(ring.emptyApprox());
}

TEST_CASE("spsc ring: FIFO order across many wrap-arounds") {
  SpscRing<Sample> ring(8);
  uint64_t next_in = 0;
  uint64_t next_out = 0;
  bool in_order = true;
  // Uneven batch sizes so the indices wrap at every offset.
  for (int round = 0; round < 1000; ++round) {
    const int n_push = 1 + round % 8;
    for (int i = 0; i < n_push; ++i) {
      const Sample s{next_in, static_cast<double>(next_in) * 0.5, static_cast<uint32_t>(round)};
      if (!ring.tryPush(s)) break;
      ++next_in;
    }
    const int n_pop = 1 + (round * 3) % 8;
    Sample s;
    for (int i = 0; i < n_pop && ring.tryPop(s); ++i) {
      in_order = in_order && s.seq == next_out && s.value == static_cast<double>(next_out) * 0.5;
      ++next_out;
    }
  }
  Sample s;
  while (ring.tryPop(s)) {
    in_order = in_order && s.seq == next_out;
    ++next_out;
  }
  CHECK(in_order);
  CHECK(next_out == next_in);
  CHECK(next_in > 3000);
}

TEST_CASE("spsc ring: two threads stream 10 million sequence numbers in order") {
  constexpr uint64_t kCount = 10'000'000;
  SpscRing<uint64_t> ring(1024);
  std::atomic<bool> timed_out{false};
  const int64_t deadline = tele::nowNs() + kStreamTimeoutNs;

  std::thread producer([&] {
    for (uint64_t i = 0; i < kCount; ++i) {
      for (uint32_t spins = 0; !ring.tryPush(i); ++spins) {
        // Two cores, other jobs: give the consumer the CPU rather than spin on a full ring.
        if (spins > 64) std::this_thread::yield();
        if ((spins & 0xffff) == 0xffff && tele::nowNs() > deadline) {
          timed_out.store(true);
          return;
        }
      }
    }
  });

  uint64_t received = 0;
  uint64_t out_of_order = 0;
  uint64_t first_bad_index = kCount;
  uint64_t v = 0;
  for (uint32_t spins = 0; received < kCount;) {
    if (ring.tryPop(v)) {
      if (v != received) {
        ++out_of_order;
        if (first_bad_index == kCount) first_bad_index = received;
      }
      ++received;
      spins = 0;
      continue;
    }
    if (++spins > 64) std::this_thread::yield();
    if ((spins & 0xffff) == 0xffff && (timed_out.load() || tele::nowNs() > deadline)) break;
  }
  producer.join();

  REQUIRE_FALSE(timed_out.load());
  CHECK(received == kCount);
  CHECK(out_of_order == 0);
  CHECK(first_bad_index == kCount);
  CHECK_FALSE(ring.tryPop(v));  // nothing extra, nothing duplicated
}

TEST_CASE("a consumer asleep on the doorbell wakes for every push and sleeps when idle") {
  SpscRing<uint64_t> ring(8);
  tele::Doorbell bell;
  std::atomic<bool> done{false};
  std::atomic<uint64_t> received{0};
  std::atomic<uint64_t> wakeups{0};
  std::thread consumer([&] {
    uint64_t expected = 1;
    while (!done.load()) {
      const uint32_t ticket = bell.ticket();
      uint64_t v = 0;
      while (ring.tryPop(v)) {
        CHECK(v == expected);
        ++expected;
        received.fetch_add(1);
      }
      bell.waitPast(ticket);
      wakeups.fetch_add(1);
    }
  });
  // Items pushed one at a time, each followed by a ring, all arrive in order.
  for (uint64_t i = 1; i <= 1000; ++i) {
    while (!ring.tryPush(i)) std::this_thread::yield();
    bell.ring();
  }
  const int64_t deadline = tele::nowNs() + kStreamTimeoutNs;
  while (received.load() < 1000 && tele::nowNs() < deadline) std::this_thread::yield();
  CHECK(received.load() == 1000);
  // Idle: no ring, no wake-up (the consumer is blocked, not spinning). All rings were done before
  // the last item was counted, so the consumer wakes at most once more, for rings it had not
  // seen when it took its ticket; a busy machine may delay that wake-up into the pause below.
  const uint64_t w = wakeups.load();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  CHECK(wakeups.load() <= w + 1);
  done.store(true);
  bell.ring();
  consumer.join();
}
