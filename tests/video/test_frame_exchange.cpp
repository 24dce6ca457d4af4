#include <doctest/doctest.h>

#include <atomic>
#include <cstring>
#include <thread>

#include "tele/video/frame_exchange.hpp"

using tele::video::FrameExchange;
using tele::video::RgbFrame;

namespace {

// Fills the frame with a value derived from `seq` in every byte, and stamps it.
void fill(RgbFrame& f, uint64_t seq) {
  std::memset(f.data(), static_cast<int>(seq * 37 % 251), f.sizeBytes());
  f.setSequence(seq);
}

// Every byte carries the value of the frame's own sequence number: never a torn frame.
bool consistent(const RgbFrame& f) {
  const auto want = static_cast<uint8_t>(f.sequence() * 37 % 251);
  for (uint8_t b : f.bytes())
    if (b != want) return false;
  return true;
}

}  // namespace

TEST_CASE("the frame exchange hands over the newest frame and counts the ones never taken") {
  FrameExchange x(8, 4);
  REQUIRE(x.enabled());
  CHECK(x.take() == nullptr);

  fill(x.back(), 1);
  x.publish();
  const RgbFrame* a = x.take();
  REQUIRE(a != nullptr);
  CHECK(a->sequence() == 1);
  CHECK(x.take() == nullptr);  // nothing newer

  // Two publishes before a take: the consumer gets the second, the first was superseded.
  fill(x.back(), 2);
  x.publish();
  fill(x.back(), 3);
  x.publish();
  CHECK(a->sequence() == 1);  // the taken frame is untouched meanwhile
  CHECK(consistent(*a));
  const RgbFrame* b = x.take();
  REQUIRE(b != nullptr);
  CHECK(b->sequence() == 3);
  CHECK(x.published() == 3);
  CHECK(x.taken() == 2);
  CHECK(x.superseded() == 1);
}

TEST_CASE("publishCopy copies size, pixels and stamps, and refuses what does not fit") {
  FrameExchange x(8, 4);
  RgbFrame src(6, 3);
  fill(src, 9);
  src.setCaptureNs(1234);
  REQUIRE(x.publishCopy(src));
  const RgbFrame* f = x.take();
  REQUIRE(f != nullptr);
  CHECK(f->width() == 6);
  CHECK(f->height() == 3);
  CHECK(f->captureNs() == 1234);
  CHECK(f->sequence() == 9);
  CHECK(consistent(*f));
  CHECK_FALSE(x.publishCopy(RgbFrame(9, 4)));
  CHECK(x.published() == 1);
  CHECK_FALSE(FrameExchange().enabled());
}

TEST_CASE("a consumer on another thread never sees a torn or older frame") {
  FrameExchange x(64, 32);
  constexpr uint64_t kFrames = 20000;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    for (uint64_t s = 1; s <= kFrames; ++s) {
      fill(x.back(), s);
      x.publish();
    }
    done.store(true);
  });
  uint64_t last = 0;
  uint64_t torn = 0;
  uint64_t backwards = 0;
  for (;;) {
    const bool finished = done.load();
    if (const RgbFrame* f = x.take()) {
      if (!consistent(*f)) ++torn;
      if (f->sequence() <= last) ++backwards;
      last = f->sequence();
    }
    if (finished && last == kFrames) break;
  }
  producer.join();
  CHECK(torn == 0);
  CHECK(backwards == 0);
  CHECK(last == kFrames);  // the newest always gets through
  CHECK(x.taken() + x.superseded() == kFrames);
}
