#include <doctest/doctest.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/threads/mailbox.hpp"

namespace {

using tele::Mailbox;

// 15 x 4 bytes: not a whole number of 64-bit words, so the last word is partly padding.
struct State {
  std::array<uint32_t, 15> fields{};
};
static_assert(sizeof(State) % sizeof(uint64_t) != 0);

State stateOf(uint32_t v) {
  State s;
  s.fields.fill(v);
  return s;
}

bool allEqual(const State& s) {
  for (const uint32_t f : s.fields) {
    if (f != s.fields[0]) return false;
  }
  return true;
}

constexpr int64_t kTimeoutNs = 300 * tele::kNsPerS;

}  // namespace

TEST_CASE("mailbox: read before the first write fails") {
  Mailbox<State> box;
  State out = stateOf(7);
  CHECK(box.version() == 0);
  CHECK_FALSE(box.read(out));
  CHECK(out.fields[0] == 7);  // untouched

  box.write(stateOf(1));
  CHECK(box.version() == 1);
  REQUIRE(box.read(out));
  CHECK(out.fields == stateOf(1).fields);

  box.write(stateOf(2));
  box.write(stateOf(3));
  CHECK(box.version() == 3);
  REQUIRE(box.read(out));
  CHECK(out.fields == stateOf(3).fields);  // only the newest value is kept
}

TEST_CASE("mailbox: readNew takes each published value once") {
  Mailbox<State> box;
  uint64_t seen = 0;
  State out = stateOf(7);
  CHECK_FALSE(box.readNew(seen, out));
  box.write(stateOf(1));
  REQUIRE(box.readNew(seen, out));
  CHECK(out.fields == stateOf(1).fields);
  CHECK(seen == 1);
  CHECK_FALSE(box.readNew(seen, out));  // nothing new
  box.write(stateOf(2));
  box.write(stateOf(3));
  REQUIRE(box.readNew(seen, out));
  CHECK(out.fields == stateOf(3).fields);
  CHECK_FALSE(box.readNew(seen, out));
}

TEST_CASE("mailbox: small and odd-sized values") {
  Mailbox<uint8_t> byte;
  uint8_t b = 0;
  CHECK_FALSE(byte.read(b));
  byte.write(200);
  REQUIRE(byte.read(b));
  CHECK(b == 200);

  struct Odd {
    char c[3];
  };
  Mailbox<Odd> odd;
  odd.write(Odd{{'a', 'b', 'c'}});
  Odd o{};
  REQUIRE(odd.read(o));
  CHECK(o.c[0] == 'a');
  CHECK(o.c[2] == 'c');
}

TEST_CASE("mailbox: concurrent readers never see a torn value and versions only grow") {
  constexpr uint32_t kWrites = 2'000'000;
  constexpr int kReaders = 2;
  Mailbox<State> box;
  std::atomic<bool> done{false};
  const int64_t deadline = tele::nowNs() + kTimeoutNs;

  struct ReaderResult {
    uint64_t reads = 0;
    uint64_t torn = 0;
    uint64_t value_went_back = 0;
    uint64_t version_went_back = 0;
    uint64_t outside_versions = 0;  // value not within [version before, version after]
    uint32_t last = 0;
  };
  std::vector<ReaderResult> results(kReaders);

  auto reader = [&](ReaderResult& r) {
    uint64_t last_version = 0;
    State s;
    auto readOnce = [&] {
      const uint64_t v1 = box.version();
      if (!box.read(s)) return;
      const uint64_t v2 = box.version();
      ++r.reads;
      if (!allEqual(s)) ++r.torn;
      // The value written by the n-th write is n, so it also names the version it came from.
      const uint32_t value = s.fields[0];
      if (value < r.last) ++r.value_went_back;
      if (v1 < last_version || v2 < v1) ++r.version_went_back;
      if (value < v1 || value > v2) ++r.outside_versions;
      r.last = value;
      last_version = v2;
    };
    while (!done.load(std::memory_order_acquire) && tele::nowNs() < deadline) readOnce();
    readOnce();  // after the writer finished: must see the final value
  };

  std::vector<std::thread> readers;
  for (auto& r : results) readers.emplace_back(reader, std::ref(r));

  std::thread writer([&] {
    for (uint32_t i = 1; i <= kWrites; ++i) {
      box.write(stateOf(i));
      // Let the readers in now and then on a 2-core machine.
      if (i % 4096 == 0) std::this_thread::yield();
    }
    done.store(true, std::memory_order_release);
  });

  writer.join();
  for (auto& t : readers) t.join();

  CHECK(box.version() == kWrites);
  for (const auto& r : results) {
    CHECK(r.reads > 0);
    CHECK(r.torn == 0);
    CHECK(r.value_went_back == 0);
    CHECK(r.version_went_back == 0);
    CHECK(r.outside_versions == 0);
    CHECK(r.last == kWrites);
  }
}
