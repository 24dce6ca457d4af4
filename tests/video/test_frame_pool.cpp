// RgbFrame and FramePool: sizes within the capacity, reuse by index, no allocation after
// construction, and frames passed between a producer and a consumer thread.
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "rt_guard.hpp"
#include "tele/core/error.hpp"
#include "tele/threads/spsc_ring.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/frame_pool.hpp"

using tele::video::FramePool;
using tele::video::RgbFrame;

TEST_CASE("rgb frame: allocated once, resized within its capacity") {
  RgbFrame f(1280, 720);
  CHECK(f.width() == 1280);
  CHECK(f.height() == 720);
  CHECK(f.stride() == 1280 * 3);
  CHECK(f.capacityBytes() == 1280u * 720u * 3u);
  CHECK(f.sizeBytes() == f.capacityBytes());
  uint8_t* const data = f.data();

  REQUIRE(f.setSize(640, 480));
  CHECK(f.width() == 640);
  CHECK(f.stride() == 640 * 3);
  CHECK(f.sizeBytes() == 640u * 480u * 3u);
  CHECK(f.bytes().size() == f.sizeBytes());
  CHECK(f.row(2) == data + 2 * 640 * 3);
  CHECK(f.data() == data);

  CHECK_FALSE(f.setSize(1281, 720));
  CHECK_FALSE(f.setSize(1280, 721));
  CHECK_FALSE(f.setSize(0, 10));
  CHECK_FALSE(f.setSize(10, -1));
  CHECK(f.width() == 640);  // unchanged by refusals
  CHECK(f.fits(1280, 720));
  CHECK_FALSE(f.fits(1920, 1080));

  f.setCaptureNs(123);
  f.setSequence(7);
  CHECK(f.captureNs() == 123);
  CHECK(f.sequence() == 7);

  CHECK_THROWS_AS(RgbFrame(0, 10), tele::Error);
  CHECK_THROWS_AS(RgbFrame(10, -5), tele::Error);
  const RgbFrame empty;
  CHECK(empty.capacityBytes() == 0);
  CHECK_FALSE(empty.fits(1, 1));
}

TEST_CASE("rgb frame: PSNR") {
  RgbFrame a(8, 8), b(8, 8);
  std::fill(a.bytes().begin(), a.bytes().end(), uint8_t{100});
  std::fill(b.bytes().begin(), b.bytes().end(), uint8_t{100});
  CHECK(std::isinf(tele::video::psnrDb(a, b)));
  b.data()[0] = 110;  // one channel of one pixel off by 10: MSE = 100 / 192
  CHECK(tele::video::psnrDb(a, b) ==
        doctest::Approx(10.0 * std::log10(255.0 * 255.0 * 192.0 / 100.0)));
  REQUIRE(b.setSize(4, 4));
  CHECK(tele::video::psnrDb(a, b) == 0.0);
}

TEST_CASE("frame pool: frames are handed out by index and reused") {
  FramePool pool(3, 640, 480);
  CHECK(pool.size() == 3);
  CHECK(pool.available() == 3);
  std::vector<uint8_t*> data;
  for (int i = 0; i < 3; ++i) data.push_back(pool.frame(i).data());

  const int a = pool.acquire(), b = pool.acquire(), c = pool.acquire();
  CHECK(std::set<int>{a, b, c} == std::set<int>{0, 1, 2});
  CHECK(pool.available() == 0);
  CHECK(pool.acquire() == FramePool::kNoFrame);

  // Fill one, hand it back, get it again: the same storage, the contents as left.
  pool.frame(b).data()[0] = 42;
  REQUIRE(pool.frame(b).setSize(320, 240));
  CHECK(pool.release(b));
  CHECK(pool.available() == 1);
  const int again = pool.acquire();
  CHECK(again == b);
  CHECK(pool.frame(again).data()[0] == 42);
  CHECK(pool.frame(again).data() == data[static_cast<size_t>(again)]);
  CHECK(pool.frame(again).maxWidth() == 640);
  CHECK(pool.frame(again).maxHeight() == 480);

  // Refused: out of range, or not out.
  CHECK_FALSE(pool.release(-1));
  CHECK_FALSE(pool.release(3));
  CHECK(pool.release(a));
  CHECK_FALSE(pool.release(a));  // twice
  CHECK(pool.available() == 1);

  // Round-robin: with everything free, successive acquire/release cycles visit every frame.
  CHECK(pool.release(again));
  CHECK(pool.release(c));
  std::set<int> seen;
  for (int i = 0; i < 6; ++i) {
    const int k = pool.acquire();
    REQUIRE(k != FramePool::kNoFrame);
    seen.insert(k);
    CHECK(pool.release(k));
  }
  CHECK(seen.size() == 3);

  CHECK_THROWS_AS(FramePool(0, 640, 480), tele::Error);
  CHECK_THROWS_AS(FramePool(2, 0, 480), tele::Error);
}

TEST_CASE("frame pool: acquire and release never allocate" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  FramePool pool(4, 1280, 720);
  tele::test::rtGuardReset();
  {
    tele::test::RtSection rt;
    for (int i = 0; i < 100; ++i) {
      const int k = pool.acquire();
      if (k == FramePool::kNoFrame) continue;
      RgbFrame& f = pool.frame(k);
      (void)f.setSize(i % 2 == 0 ? 640 : 1280, i % 2 == 0 ? 480 : 720);
      f.setCaptureNs(i);
      f.row(0)[0] = static_cast<uint8_t>(i);
      if (i % 3 != 0) (void)pool.release(k);
    }
  }
  CHECK(tele::test::rtGuardCounts().total() == 0);
}

TEST_CASE("frame pool: a producer and a consumer thread pass frames by index") {
  // The producer fills frames with their sequence number, the consumer checks and releases
  // them; indices travel through an SPSC ring. No frame is seen by both at once.
  constexpr int kFrames = 20000;
  FramePool pool(4, 64, 48);
  tele::SpscRing<int> ring(8);
  std::atomic<bool> failed{false};
  std::thread consumer([&] {
    for (int expect = 0; expect < kFrames;) {
      int k = 0;
      if (!ring.tryPop(k)) {
        std::this_thread::yield();
        continue;
      }
      const RgbFrame& f = pool.frame(k);
      const uint8_t tag = static_cast<uint8_t>(expect);
      if (f.sequence() != static_cast<uint64_t>(expect) || f.row(0)[0] != tag ||
          f.row(f.height() - 1)[f.width() * 3 - 1] != tag) {
        failed = true;
      }
      if (!pool.release(k)) failed = true;
      ++expect;
    }
  });
  for (int i = 0; i < kFrames;) {
    const int k = pool.acquire();
    if (k == FramePool::kNoFrame) {
      std::this_thread::yield();
      continue;
    }
    RgbFrame& f = pool.frame(k);
    std::fill(f.bytes().begin(), f.bytes().end(), static_cast<uint8_t>(i));
    f.setSequence(static_cast<uint64_t>(i));
    while (!ring.tryPush(k)) std::this_thread::yield();
    ++i;
  }
  consumer.join();
  CHECK_FALSE(failed.load());
  CHECK(pool.available() == 4);
}
