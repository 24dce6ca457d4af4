// VideoFragmenter and FrameReassembler: layout, round trips, loss, reordering, duplication,
// hostile headers, accounting, and no allocation on the receive path.
#include <doctest/doctest.h>

#include <algorithm>
#include <cstddef>
#include <memory>
#include <optional>
#include <ostream>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "rt_guard.hpp"
#include "tele/core/error.hpp"
#include "tele/net/frame_reassembly.hpp"
#include "tele/net/video_fragmenter.hpp"
#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;
using R = FrameReassembler::Result;

namespace tele::net {
// For doctest's messages.
std::ostream& operator<<(std::ostream& os, FrameReassembler::Result r) {
  switch (r) {
    case R::kStored: return os << "stored";
    case R::kCompleted: return os << "completed";
    case R::kDuplicate: return os << "duplicate";
    case R::kLate: return os << "late";
    case R::kStale: return os << "stale";
    case R::kInconsistent: return os << "inconsistent";
    case R::kTooLarge: return os << "too_large";
  }
  return os << "?";
}
}  // namespace tele::net

namespace {

constexpr int64_t kMs = 1'000'000;

struct TestFrame {
  VideoFrameInfo info;
  std::vector<uint8_t> bytes;
};

TestFrame makeFrame(uint32_t id, size_t size, uint64_t seed = 0) {
  TestFrame f;
  f.info = VideoFrameInfo{id, 1'000'000'000 + int64_t{id} * 33 * kMs, 640, 480, 80};
  std::mt19937_64 rng(seed * 1'000'003 + id);
  f.bytes.resize(size);
  for (auto& b : f.bytes) b = static_cast<uint8_t>(rng());
  return f;
}

using Datagram = std::vector<uint8_t>;

std::vector<Datagram> datagramsOf(const TestFrame& f, size_t max_datagram = kMaxDatagram) {
  const VideoFragmenter frag(f.bytes, f.info, max_datagram);
  REQUIRE(frag.valid());
  std::vector<Datagram> out;
  for (size_t i = 0; i < frag.fragmentCount(); ++i) {
    Datagram d(kMaxDatagram);
    const size_t n =
        frag.encodeFragment(i, Header{MsgType::kVideoFragment, static_cast<uint32_t>(i), 7}, d);
    REQUIRE(n > 0);
    d.resize(n);
    out.push_back(std::move(d));
  }
  return out;
}

// Decodes one datagram and offers it; nullopt when the decoder rejects it.
std::optional<R> offer(FrameReassembler& r, std::span<const uint8_t> d, int64_t t_ns) {
  Message m;
  if (decode(d, m) != DecodeError::kOk) return std::nullopt;
  const auto* v = std::get_if<VideoFragmentMsg>(&m.payload);
  if (v == nullptr) return std::nullopt;
  return r.add(*v, t_ns);
}

bool sameBytes(std::span<const uint8_t> a, const std::vector<uint8_t>& b) {
  return std::equal(a.begin(), a.end(), b.begin(), b.end());
}

// Offers every datagram in order; returns how many completed a frame, checking each completed
// frame against `f`.
int feedAll(FrameReassembler& r, const std::vector<Datagram>& ds, const TestFrame& f,
            int64_t t_ns = 0) {
  int completions = 0;
  for (const auto& d : ds) {
    const auto res = offer(r, d, t_ns);
    REQUIRE(res.has_value());
    if (*res == R::kCompleted) {
      ++completions;
      REQUIRE(r.completed() != nullptr);
      CHECK(r.completed()->frame_id == f.info.frame_id);
      CHECK(sameBytes(r.completed()->bytes, f.bytes));
    }
  }
  return completions;
}

}  // namespace

TEST_CASE("the fragmenter lays frames out in equal fragments but the last") {
  SUBCASE("sizes around the fragment size") {
    constexpr size_t kS = kMaxVideoFragmentData;
    for (const size_t size : {size_t{0}, size_t{1}, kS - 1, kS, kS + 1, 2 * kS, 2 * kS + 1,
                              7 * kS - 3, size_t{100'000}}) {
      CAPTURE(size);
      const TestFrame f = makeFrame(1, size);
      const VideoFragmenter frag(f.bytes, f.info);
      REQUIRE(frag.valid());
      CHECK(frag.fragmentDataSize() == kS);
      CHECK(frag.fragmentCount() == std::max<size_t>(1, (size + kS - 1) / kS));
      size_t covered = 0;
      for (size_t i = 0; i < frag.fragmentCount(); ++i) {
        const VideoFragmentMsg m = frag.fragment(i);
        CHECK(m.fragment_index == i);
        CHECK(m.fragment_count == frag.fragmentCount());
        CHECK(m.offset == covered);
        CHECK(m.frame_bytes == size);
        if (i + 1 < frag.fragmentCount()) {
          CHECK(m.data.size() == kS);
        } else {
          CHECK(m.data.size() <= kS);
          CHECK((m.data.size() > 0 || size == 0));
        }
        covered += m.data.size();
        std::vector<uint8_t> buf(kMaxDatagram);
        const size_t n = frag.encodeFragment(i, Header{}, buf);
        CHECK(n == kHeaderSize + kVideoFragmentFixedSize + m.data.size());
        CHECK(n <= frag.maxDatagramSize());
        CHECK(n <= kMaxDatagram);
      }
      CHECK(covered == size);
    }
  }
  SUBCASE("a smaller datagram limit") {
    const TestFrame f = makeFrame(2, 1000);
    const VideoFragmenter frag(f.bytes, f.info, 156);  // 100 data bytes a fragment
    REQUIRE(frag.valid());
    CHECK(frag.fragmentDataSize() == 100);
    CHECK(frag.fragmentCount() == 10);
    CHECK(frag.maxDatagramSize() == 156);
    const VideoFragmenter big(f.bytes, f.info, 100'000);  // clamped to kMaxDatagram
    CHECK(big.fragmentDataSize() == kMaxVideoFragmentData);
    CHECK(big.fragmentCount() == 1);
  }
  SUBCASE("invalid frames produce no fragments") {
    const TestFrame f = makeFrame(3, 100);
    VideoFrameInfo info = f.info;
    info.width = 0;
    CHECK_FALSE(VideoFragmenter(f.bytes, info).valid());
    info = f.info;
    info.height = 0;
    CHECK(VideoFragmenter(f.bytes, info).fragmentCount() == 0);
    CHECK_FALSE(VideoFragmenter(f.bytes, f.info, VideoFragmenter::kMinDatagram - 1).valid());
    CHECK(VideoFragmenter(f.bytes, f.info, VideoFragmenter::kMinDatagram).fragmentCount() == 100);
    const std::vector<uint8_t> huge(size_t{kMaxFrameBytes} + 1);
    CHECK_FALSE(VideoFragmenter(huge, f.info).valid());
    CHECK(VideoFragmenter(std::span(huge).first(kMaxFrameBytes), f.info).valid());
    // One data byte per fragment: 65535 fragments is the most a u16 count holds.
    CHECK(VideoFragmenter(std::span(huge).first(65535), f.info, VideoFragmenter::kMinDatagram)
              .valid());
    CHECK_FALSE(VideoFragmenter(std::span(huge).first(65536), f.info, VideoFragmenter::kMinDatagram)
                    .valid());
  }
  SUBCASE("encodeFragment refuses a bad index or a small buffer") {
    const TestFrame f = makeFrame(4, 3000);
    const VideoFragmenter frag(f.bytes, f.info);
    std::vector<uint8_t> buf(kMaxDatagram);
    CHECK(frag.encodeFragment(frag.fragmentCount(), Header{}, buf) == 0);
    std::vector<uint8_t> small(kMaxDatagram - 1);
    CHECK(frag.encodeFragment(0, Header{}, small) == 0);
    CHECK(frag.encodeFragment(2, Header{}, small) > 0);  // the short last one fits
  }
}

TEST_CASE("fragment and reassemble round trip, every byte equal") {
  FrameReassembler r(4, 64 * 1024);
  std::vector<size_t> sizes;
  for (size_t s = 0; s <= 5 * kMaxVideoFragmentData + 10; s += 97) sizes.push_back(s);
  for (size_t k = 1; k <= 5; ++k) {
    sizes.push_back(k * kMaxVideoFragmentData - 1);
    sizes.push_back(k * kMaxVideoFragmentData);
    sizes.push_back(k * kMaxVideoFragmentData + 1);
  }
  uint32_t id = 10;
  for (const size_t max_datagram : {kMaxDatagram, size_t{200}, VideoFragmenter::kMinDatagram}) {
    for (const size_t size : sizes) {
      if (max_datagram == VideoFragmenter::kMinDatagram && size > 4000) continue;
      CAPTURE(max_datagram);
      CAPTURE(size);
      const TestFrame f = makeFrame(++id, size);
      const auto ds = datagramsOf(f, max_datagram);
      for (size_t i = 0; i + 1 < ds.size(); ++i) {
        REQUIRE(offer(r, ds[i], int64_t{id} * kMs) == R::kStored);
        CHECK(r.completed() == nullptr);
      }
      REQUIRE(offer(r, ds.back(), int64_t{id} * kMs + 5) == R::kCompleted);
      const CompletedFrame* c = r.completed();
      REQUIRE(c != nullptr);
      CHECK(c->frame_id == id);
      CHECK(c->capture_ns == f.info.capture_ns);
      CHECK(c->first_ns == int64_t{id} * kMs + (ds.size() == 1 ? 5 : 0));
      CHECK(c->complete_ns == int64_t{id} * kMs + 5);
      CHECK(c->width == 640);
      CHECK(c->height == 480);
      CHECK(c->quality == 80);
      CHECK(c->codec == VideoCodec::kJpeg);
      CHECK(c->bytes.size() == size);
      CHECK(sameBytes(c->bytes, f.bytes));
    }
  }
  CHECK(r.counters().frames_completed == id - 10);
  CHECK(r.counters().frames_dropped == 0);
  CHECK(r.pendingFrames() == 0);
}

TEST_CASE("fragments in random order complete the frame on the last one") {
  FrameReassembler r(2, 256 * 1024);
  std::mt19937_64 rng(99);
  for (uint32_t id = 1; id <= 60; ++id) {
    const TestFrame f = makeFrame(id, rng() % (40 * kMaxVideoFragmentData), 5);
    auto ds = datagramsOf(f, id % 2 == 0 ? kMaxDatagram : 300);
    std::shuffle(ds.begin(), ds.end(), rng);
    CHECK(feedAll(r, ds, f) == 1);
  }
  CHECK(r.counters().frames_completed == 60);
  CHECK(r.counters().fragments_duplicate == 0);

  SUBCASE("the largest fragment count the bitmap holds") {
    FrameReassembler one(1, 8192);
    const TestFrame f = makeFrame(1000, FrameReassembler::kMaxFragments);
    auto ds = datagramsOf(f, VideoFragmenter::kMinDatagram);  // one byte a fragment
    REQUIRE(ds.size() == FrameReassembler::kMaxFragments);
    std::shuffle(ds.begin(), ds.end(), rng);
    CHECK(feedAll(one, ds, f) == 1);
  }
}

TEST_CASE("duplicated fragments are ignored and counted") {
  FrameReassembler r(4, 64 * 1024);
  const TestFrame f = makeFrame(1, 5 * kMaxVideoFragmentData + 3);
  const auto ds = datagramsOf(f);
  REQUIRE(ds.size() == 6);
  std::vector<Datagram> doubled;
  for (const auto& d : ds) {
    doubled.push_back(d);
    doubled.push_back(d);
  }
  CHECK(feedAll(r, doubled, f) == 1);
  // Five copies while filling, one after completion.
  CHECK(r.counters().fragments_duplicate == 6);
  CHECK(r.counters().fragments_received == 12);
  CHECK(r.counters().frames_completed == 1);
  CHECK(offer(r, ds[0], 0) == R::kDuplicate);
  CHECK(r.counters().frames_stale == 0);
}

TEST_CASE("a frame that lost a fragment is dropped and counted; the next one completes") {
  FrameReassembler r(4, 64 * 1024);
  const TestFrame f1 = makeFrame(1, 4 * kMaxVideoFragmentData);
  const TestFrame f2 = makeFrame(2, 3 * kMaxVideoFragmentData);
  auto d1 = datagramsOf(f1);
  const Datagram lost = d1[2];
  d1.erase(d1.begin() + 2);
  CHECK(feedAll(r, d1, f1, 0) == 0);
  CHECK(r.pendingFrames() == 1);
  CHECK(feedAll(r, datagramsOf(f2), f2, 33 * kMs) == 1);
  CHECK(r.counters().frames_completed == 1);
  CHECK(r.counters().frames_dropped == 1);
  CHECK(r.counters().frames_superseded == 1);
  CHECK(r.pendingFrames() == 0);
  // The lost fragment turning up late does not reopen the frame.
  CHECK(offer(r, lost, 40 * kMs) == R::kLate);
  CHECK(r.counters().fragments_late == 1);
  CHECK(r.pendingFrames() == 0);
}

TEST_CASE("interleaved fragments of several frames") {
  FrameReassembler r(4, 64 * 1024);
  SUBCASE("two frames of the same size, round robin") {
    const TestFrame a = makeFrame(1, 4 * kMaxVideoFragmentData - 10);
    const TestFrame b = makeFrame(2, 4 * kMaxVideoFragmentData - 20);
    const auto da = datagramsOf(a), db = datagramsOf(b);
    std::vector<R> results;
    for (size_t i = 0; i < da.size(); ++i) {
      results.push_back(*offer(r, da[i], 0));
      if (results.back() == R::kCompleted) CHECK(sameBytes(r.completed()->bytes, a.bytes));
      results.push_back(*offer(r, db[i], 0));
      if (results.back() == R::kCompleted) CHECK(sameBytes(r.completed()->bytes, b.bytes));
    }
    CHECK(std::count(results.begin(), results.end(), R::kCompleted) == 2);
    CHECK(r.counters().frames_completed == 2);
  }
  SUBCASE("three frames completing in id order") {
    const std::vector<TestFrame> fs = {makeFrame(1, 2 * kMaxVideoFragmentData),
                                       makeFrame(2, 4 * kMaxVideoFragmentData),
                                       makeFrame(3, 6 * kMaxVideoFragmentData)};
    std::vector<std::vector<Datagram>> ds;
    for (const auto& f : fs) ds.push_back(datagramsOf(f));
    std::vector<uint32_t> completed_ids;
    for (size_t i = 0; i < 6; ++i) {
      for (size_t k = 0; k < 3; ++k) {
        if (i >= ds[k].size()) continue;
        if (offer(r, ds[k][i], 0) == R::kCompleted) {
          completed_ids.push_back(r.completed()->frame_id);
          CHECK(sameBytes(r.completed()->bytes, fs[k].bytes));
        }
      }
    }
    CHECK(completed_ids == std::vector<uint32_t>{1, 2, 3});
    CHECK(r.counters().frames_dropped == 0);
  }
  SUBCASE("a newer frame completing first drops the older incomplete one") {
    const TestFrame a = makeFrame(1, 6 * kMaxVideoFragmentData);
    const TestFrame b = makeFrame(2, 2 * kMaxVideoFragmentData);
    const auto da = datagramsOf(a), db = datagramsOf(b);
    CHECK(offer(r, da[0], 0) == R::kStored);
    CHECK(offer(r, db[0], 0) == R::kStored);
    CHECK(offer(r, da[1], 0) == R::kStored);
    CHECK(offer(r, db[1], 0) == R::kCompleted);
    CHECK(r.completed()->frame_id == 2);
    CHECK(r.counters().frames_superseded == 1);
    CHECK(offer(r, da[2], 0) == R::kLate);
  }
}

TEST_CASE("frames older than the newest completed one are stale") {
  FrameReassembler r(4, 64 * 1024);
  const TestFrame f4 = makeFrame(4, 3 * kMaxVideoFragmentData);
  const TestFrame f5 = makeFrame(5, 3 * kMaxVideoFragmentData);
  CHECK(feedAll(r, datagramsOf(f5), f5) == 1);
  const auto d4 = datagramsOf(f4);
  CHECK(offer(r, d4[0], 0) == R::kStale);
  CHECK(offer(r, d4[1], 0) == R::kLate);
  CHECK(offer(r, d4[2], 0) == R::kLate);
  CHECK(r.counters().frames_stale == 1);  // counted once per frame
  CHECK(r.counters().fragments_late == 2);
  CHECK(r.counters().frames_completed == 1);
  CHECK(r.pendingFrames() == 0);
  // Newer frames go on.
  const TestFrame f6 = makeFrame(6, 10);
  CHECK(feedAll(r, datagramsOf(f6), f6) == 1);

  SUBCASE("frame ids wrap") {
    FrameReassembler w(2, 64 * 1024);
    for (const uint32_t id : {0xFFFFFFFEu, 0xFFFFFFFFu, 0u, 1u}) {
      const TestFrame f = makeFrame(id, 2000);
      CHECK(feedAll(w, datagramsOf(f), f) == 1);
    }
    CHECK(offer(w, datagramsOf(makeFrame(0xFFFFFFF0u, 2000))[0], 0) == R::kStale);
  }
  SUBCASE("a frame id far behind is a restarted sender") {
    FrameReassembler w(2, 64 * 1024);
    const TestFrame f1000 = makeFrame(1000, 2000);
    CHECK(feedAll(w, datagramsOf(f1000), f1000) == 1);
    const TestFrame near = makeFrame(1000 - FrameReassembler::kFrameIdWindow + 1, 2000);
    CHECK(offer(w, datagramsOf(near)[0], 0) == R::kStale);
    const TestFrame f0 = makeFrame(0, 2000);
    CHECK(feedAll(w, datagramsOf(f0), f0) == 1);
    const TestFrame f1 = makeFrame(1, 2000);
    CHECK(feedAll(w, datagramsOf(f1), f1) == 1);
  }
  SUBCASE("reset forgets the history") {
    r.reset();
    CHECK(feedAll(r, d4, f4) == 1);
  }
}

TEST_CASE("when every slot is busy the frame that started first is evicted") {
  FrameReassembler r(2, 64 * 1024);
  const TestFrame f1 = makeFrame(1, 3000), f2 = makeFrame(2, 3000), f3 = makeFrame(3, 3000);
  const auto d1 = datagramsOf(f1), d2 = datagramsOf(f2), d3 = datagramsOf(f3);
  CHECK(offer(r, d1[0], 1 * kMs) == R::kStored);
  CHECK(offer(r, d2[0], 2 * kMs) == R::kStored);
  CHECK(r.pendingFrames() == 2);
  CHECK(offer(r, d3[0], 3 * kMs) == R::kStored);
  CHECK(r.counters().frames_evicted == 1);
  CHECK(r.counters().frames_dropped == 1);
  CHECK(r.pendingFrames() == 2);
  CHECK(offer(r, d1[1], 4 * kMs) == R::kLate);  // frame 1 is gone for good
  CHECK(offer(r, d2[1], 5 * kMs) == R::kStored);
  CHECK(offer(r, d2[2], 5 * kMs) == R::kCompleted);
  CHECK(sameBytes(r.completed()->bytes, f2.bytes));
  CHECK(offer(r, d3[2], 6 * kMs) == R::kStored);
  CHECK(offer(r, d3[1], 6 * kMs) == R::kCompleted);
  CHECK(sameBytes(r.completed()->bytes, f3.bytes));
  CHECK(r.counters().frames_completed == 2);
  CHECK(r.counters().frames_dropped == 1);
}

TEST_CASE("incomplete frames expire after the timeout") {
  FrameReassembler r(4, 64 * 1024, 500 * kMs);
  const TestFrame f1 = makeFrame(1, 3000), f2 = makeFrame(2, 3000), f3 = makeFrame(3, 3000);
  const auto d1 = datagramsOf(f1), d2 = datagramsOf(f2), d3 = datagramsOf(f3);
  CHECK(offer(r, d1[0], 0) == R::kStored);
  CHECK(r.expire(500 * kMs) == 0);
  CHECK(r.pendingFrames() == 1);
  CHECK(r.expire(500 * kMs + 1) == 1);
  CHECK(r.counters().frames_expired == 1);
  CHECK(r.counters().frames_dropped == 1);
  CHECK(r.pendingFrames() == 0);
  CHECK(offer(r, d1[1], 501 * kMs) == R::kLate);
  // add() expires too.
  CHECK(offer(r, d2[0], 1000 * kMs) == R::kStored);
  CHECK(offer(r, d3[0], 1600 * kMs) == R::kStored);
  CHECK(r.counters().frames_expired == 2);
  CHECK(r.pendingFrames() == 1);
  CHECK(offer(r, d3[1], 1700 * kMs) == R::kStored);
  CHECK(offer(r, d3[2], 1700 * kMs) == R::kCompleted);
  // expire() leaves the completed frame alone.
  CHECK(r.expire(100'000 * kMs) == 0);
  REQUIRE(r.completed() != nullptr);
  CHECK(sameBytes(r.completed()->bytes, f3.bytes));
}

TEST_CASE("a completed frame stays valid until the next add or release") {
  FrameReassembler r(1, 8192);
  const TestFrame f1 = makeFrame(1, 5000), f2 = makeFrame(2, 5000);
  const auto d1 = datagramsOf(f1), d2 = datagramsOf(f2);
  CHECK(feedAll(r, d1, f1) == 1);
  REQUIRE(r.completed() != nullptr);
  CHECK(sameBytes(r.completed()->bytes, f1.bytes));
  // With one slot, the next frame reuses the completed frame's slot: add() releases it first.
  CHECK(offer(r, d2[0], 0) == R::kStored);
  CHECK(r.completed() == nullptr);
  CHECK(r.counters().frames_dropped == 0);
  CHECK(offer(r, d2[1], 0) == R::kStored);
  CHECK(offer(r, d2[2], 0) == R::kStored);
  CHECK(offer(r, d2[3], 0) == R::kCompleted);
  r.release();
  CHECK(r.completed() == nullptr);
  r.release();  // twice is harmless
}

TEST_CASE("frames too large for the reassembler are rejected and counted once") {
  FrameReassembler r(2, 4096);
  const TestFrame big = makeFrame(1, 5000);
  const auto ds = datagramsOf(big);
  REQUIRE(ds.size() == 4);
  CHECK(offer(r, ds[0], 0) == R::kTooLarge);
  for (size_t i = 1; i < ds.size(); ++i) CHECK(offer(r, ds[i], 0) == R::kLate);
  CHECK(r.counters().frames_too_large == 1);
  CHECK(r.pendingFrames() == 0);
  // More fragments than the bitmap holds.
  FrameReassembler wide(1, 8192);
  const TestFrame many = makeFrame(2, FrameReassembler::kMaxFragments + 1);
  CHECK(offer(wide, datagramsOf(many, VideoFragmenter::kMinDatagram)[5], 0) == R::kTooLarge);
  const TestFrame fits = makeFrame(3, 4096);
  CHECK(feedAll(r, datagramsOf(fits), fits) == 1);
}

TEST_CASE("the constructor refuses unusable sizes") {
  CHECK_THROWS_AS(FrameReassembler(0, 1024), tele::Error);
  CHECK_THROWS_AS(FrameReassembler(1, size_t{kMaxFrameBytes} + 1), tele::Error);
  CHECK_THROWS_AS(FrameReassembler(1, 1024, 0), tele::Error);
  const FrameReassembler r(3, 1024, 7);
  CHECK(r.slotCount() == 3);
  CHECK(r.maxFrameBytes() == 1024);
  CHECK(r.timeoutNs() == 7);
}

TEST_CASE("fragments inconsistent with their frame or the layout are rejected") {
  FrameReassembler r(4, 64 * 1024);
  const TestFrame f = makeFrame(7, 4 * 1000 + 10);
  const VideoFragmenter frag(f.bytes, f.info, kHeaderSize + kVideoFragmentFixedSize + 1000);
  REQUIRE(frag.fragmentCount() == 5);
  REQUIRE(r.add(frag.fragment(0), 0) == R::kStored);
  const std::vector<uint8_t> other(1000, 0xEE);

  auto expectInconsistent = [&](VideoFragmentMsg m) {
    const uint64_t before = r.counters().fragments_inconsistent;
    CHECK(r.add(m, 0) == R::kInconsistent);
    CHECK(r.counters().fragments_inconsistent == before + 1);
  };
  VideoFragmentMsg m = frag.fragment(1);
  m.fragment_count = 6;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.frame_bytes += 1;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.width = 320;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.height = 240;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.quality = 50;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.capture_ns += 1;
  expectInconsistent(m);
  m = frag.fragment(1);
  m.codec = static_cast<VideoCodec>(2);
  expectInconsistent(m);
  m = frag.fragment(1);
  m.offset = 1001;  // not at index * stride
  expectInconsistent(m);
  m = frag.fragment(1);
  m.data = m.data.first(999);  // a non-last fragment shorter than the stride
  expectInconsistent(m);
  m = frag.fragment(4);
  m.offset = 4001;  // the last fragment must end the frame
  m.data = m.data.first(9);
  expectInconsistent(m);
  m = frag.fragment(3);
  m.fragment_index = 4;  // a full fragment claiming to be the last: ends before the frame does
  expectInconsistent(m);
  m = frag.fragment(2);
  m.offset = 64 * 1024;  // beyond the frame (hand-made: the decoder would refuse it)
  expectInconsistent(m);
  m = frag.fragment(2);
  m.fragment_index = 9;  // index >= count
  expectInconsistent(m);
  m = frag.fragment(2);
  m.data = other;  // same size, other bytes: indistinguishable, accepted (no checksum)
  CHECK(r.add(frag.fragment(2), 0) == R::kStored);
  CHECK(r.add(m, 0) == R::kDuplicate);  // first one stored wins

  // A first fragment that contradicts the layout opens no slot.
  VideoFragmentMsg lone = frag.fragment(1);
  lone.frame_id = 8;
  lone.offset = 7;
  CHECK(r.add(lone, 0) == R::kInconsistent);
  lone = frag.fragment(0);
  lone.frame_id = 8;
  lone.width = 0;
  CHECK(r.add(lone, 0) == R::kInconsistent);
  lone = frag.fragment(0);
  lone.frame_id = 8;
  lone.fragment_count = 0;
  CHECK(r.add(lone, 0) == R::kInconsistent);
  lone = frag.fragment(0);
  lone.frame_id = 8;
  lone.fragment_count = 1;  // one fragment that is not the whole frame
  CHECK(r.add(lone, 0) == R::kInconsistent);
  CHECK(r.pendingFrames() == 1);

  // The genuine rest still completes the frame, byte for byte.
  CHECK(r.add(frag.fragment(1), 0) == R::kStored);
  CHECK(r.add(frag.fragment(3), 0) == R::kStored);
  CHECK(r.add(frag.fragment(4), 0) == R::kCompleted);
  CHECK(sameBytes(r.completed()->bytes, f.bytes));
}

TEST_CASE("mutated fragment headers never crash and never complete a frame with wrong bytes") {
  std::mt19937_64 rng(4242);
  FrameReassembler r(3, 16 * 1024);
  int completions = 0;
  int forged_skipped = 0;
  for (uint32_t trial = 0; trial < 3000; ++trial) {
    r.reset();
    const TestFrame f = makeFrame(1000 + trial, rng() % (5 * kMaxVideoFragmentData), trial);
    const auto genuine = datagramsOf(f, trial % 2 == 0 ? kMaxDatagram : 200);
    std::vector<Datagram> feed = genuine;
    for (const auto& g : genuine) {
      const int copies = static_cast<int>(rng() % 3);
      for (int c = 0; c < copies; ++c) {
        Datagram d = g;
        const int flips = 1 + static_cast<int>(rng() % 3);
        for (int k = 0; k < flips; ++k) {
          d[rng() % (kHeaderSize + kVideoFragmentFixedSize)] ^=
              static_cast<uint8_t>(1u << (rng() % 8));
        }
        // A well-formed fragment whose header now puts the frame's bytes at another place of the
        // same frame cannot be told from a genuine one (no checksum): the test leaves those out.
        Message m;
        if (decode(d, m) == DecodeError::kOk) {
          const auto& v = std::get<VideoFragmentMsg>(m.payload);
          const bool honest = v.frame_bytes == f.bytes.size() &&
                              v.offset + v.data.size() <= f.bytes.size() &&
                              std::equal(v.data.begin(), v.data.end(), f.bytes.begin() + v.offset);
          if (!honest) {
            ++forged_skipped;
            continue;
          }
        }
        feed.push_back(std::move(d));
      }
    }
    std::shuffle(feed.begin(), feed.end(), rng);
    for (const auto& d : feed) {
      if (offer(r, d, 0) == R::kCompleted) {
        ++completions;
        REQUIRE(sameBytes(r.completed()->bytes, f.bytes));
      }
    }
  }
  MESSAGE("completions " << completions << ", forged datagrams left out " << forged_skipped);
  CHECK(completions > 1000);
  CHECK(r.counters().fragments_inconsistent > 0);
}

TEST_CASE("arbitrary mutations of many frames never crash the decoder or the reassembler") {
  std::mt19937_64 rng(777);
  FrameReassembler r(4, 32 * 1024, 50 * kMs);
  std::vector<Datagram> pool;
  for (uint32_t id = 1; id <= 40; ++id) {
    for (auto& d : datagramsOf(makeFrame(id, rng() % 20'000), id % 3 == 0 ? 100 : kMaxDatagram)) {
      pool.push_back(std::move(d));
    }
  }
  int64_t t = 0;
  uint64_t offered = 0;
  for (int i = 0; i < 100'000; ++i) {
    Datagram b = pool[rng() % pool.size()];
    const int mutations = static_cast<int>(rng() % 4);
    for (int k = 0; k < mutations; ++k) {
      switch (rng() % 4) {
        case 0:
          if (!b.empty()) b[rng() % b.size()] ^= static_cast<uint8_t>(1u << (rng() % 8));
          break;
        case 1: b.resize(rng() % (b.size() + 1)); break;
        case 2: b.push_back(static_cast<uint8_t>(rng())); break;
        default:
          if (b.size() > kHeaderSize + 8) b[kHeaderSize + rng() % 8] = static_cast<uint8_t>(rng());
          break;
      }
    }
    // Exact-size copy, so that AddressSanitizer catches any read past the datagram.
    std::unique_ptr<uint8_t[]> exact(new uint8_t[b.size() + 1]);
    std::copy(b.begin(), b.end(), exact.get());
    t += static_cast<int64_t>(rng() % (2 * kMs));
    const auto res = offer(r, std::span<const uint8_t>(exact.get(), b.size()), t);
    if (!res) continue;
    ++offered;
    if (*res == R::kCompleted) {
      const CompletedFrame* c = r.completed();
      REQUIRE(c != nullptr);
      REQUIRE(c->bytes.size() <= r.maxFrameBytes());
      REQUIRE(c->width > 0);
      REQUIRE(c->height > 0);
    }
    REQUIRE(r.pendingFrames() <= r.slotCount());
  }
  const auto& c = r.counters();
  CHECK(c.fragments_received == offered);
  CHECK(c.frames_dropped == c.frames_evicted + c.frames_expired + c.frames_superseded);
  CHECK(c.frames_completed > 0);
}

TEST_CASE("property: loss, reordering and duplication of 500 frames") {
  constexpr uint32_t kFrames = 500;
  constexpr uint32_t kFirstId = 0xFFFFFF00u;  // wraps during the run
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<TestFrame> frames;
  struct Arrival {
    int64_t t_ns;
    size_t frame;
    size_t fragment;
  };
  std::vector<std::vector<Datagram>> datagrams;
  std::vector<Arrival> arrivals;
  for (uint32_t k = 0; k < kFrames; ++k) {
    const size_t size = rng() % 4 == 0 ? (1 + rng() % 8) * kMaxVideoFragmentData
                                       : rng() % (8 * kMaxVideoFragmentData);
    frames.push_back(makeFrame(kFirstId + k, size, 11));
    datagrams.push_back(datagramsOf(frames.back()));
    const int64_t sent = int64_t{k} * 33 * kMs;
    for (size_t i = 0; i < datagrams.back().size(); ++i) {
      const int64_t t = sent + static_cast<int64_t>(i) * 10'000;
      if (u(rng) < 0.2) continue;  // lost
      auto delay = [&] { return 5 * kMs + static_cast<int64_t>(u(rng) * 40.0 * kMs); };
      arrivals.push_back({t + delay(), k, i});
      if (u(rng) < 0.1) arrivals.push_back({t + delay(), k, i});  // duplicated
    }
  }
  std::stable_sort(arrivals.begin(), arrivals.end(),
                   [](const Arrival& a, const Arrival& b) { return a.t_ns < b.t_ns; });

  FrameReassembler r(4, 16 * kMaxVideoFragmentData, 500 * kMs);
  std::set<size_t> arrived;
  std::set<uint32_t> completed_ids;
  std::optional<uint32_t> last_completed;
  size_t reordered = 0;
  for (size_t i = 0; i < arrivals.size(); ++i) {
    const Arrival& a = arrivals[i];
    if (i > 0 && a.frame < arrivals[i - 1].frame) ++reordered;
    arrived.insert(a.frame);
    const auto res = offer(r, datagrams[a.frame][a.fragment], a.t_ns);
    REQUIRE(res.has_value());
    if (*res != R::kCompleted) continue;
    const CompletedFrame* c = r.completed();
    REQUIRE(c != nullptr);
    const size_t k = c->frame_id - kFirstId;
    REQUIRE(k < kFrames);
    CHECK(sameBytes(c->bytes, frames[k].bytes));
    CHECK(c->capture_ns == frames[k].info.capture_ns);
    CHECK(completed_ids.insert(c->frame_id).second);  // at most once
    if (last_completed) CHECK(static_cast<int32_t>(c->frame_id - *last_completed) > 0);
    last_completed = c->frame_id;
  }
  r.expire(arrivals.back().t_ns + 1'000 * kMs);
  const auto& c = r.counters();
  MESSAGE("frames with an arrival " << arrived.size() << ", completed " << c.frames_completed
                                    << ", dropped " << c.frames_dropped << " (evicted "
                                    << c.frames_evicted << ", expired " << c.frames_expired
                                    << ", superseded " << c.frames_superseded << "), stale "
                                    << c.frames_stale << "; reordered arrivals " << reordered);
  CHECK(reordered > 50);
  CHECK(c.fragments_received == arrivals.size());
  CHECK(c.frames_completed == completed_ids.size());
  CHECK(c.frames_completed > 100);
  CHECK(c.frames_dropped > 50);
  CHECK(c.frames_too_large == 0);
  CHECK(c.fragments_inconsistent == 0);
  CHECK(c.fragments_duplicate > 0);
  CHECK(c.frames_completed + c.frames_dropped + c.frames_stale == arrived.size());
  CHECK(r.pendingFrames() == 0);
}

TEST_CASE("the receive path does not allocate, lock or print") {
  if (!test::rtGuardActive()) {
    MESSAGE("skipped: " << std::string(test::rtGuardStatus()));
    return;
  }
  FrameReassembler r(3, 64 * 1024);
  std::vector<std::vector<Datagram>> frames;
  std::vector<TestFrame> sources;
  for (uint32_t id = 1; id <= 30; ++id) {
    sources.push_back(makeFrame(id, (id * 7919) % 30'000));
    frames.push_back(datagramsOf(sources.back()));
  }
  std::vector<uint8_t> out(kMaxDatagram);
  Message m;
  size_t completions = 0;
  test::rtGuardReset();
  {
    test::RtSection rt;
    int64_t t = 0;
    for (size_t k = 0; k < frames.size(); ++k) {
      // Drop one fragment of every fifth frame, so eviction, supersession and expiry all run.
      for (size_t i = 0; i < frames[k].size(); ++i) {
        if (k % 5 == 0 && i == 0) continue;
        t += 100'000;
        if (decode(frames[k][i], m) != DecodeError::kOk) continue;
        if (r.add(std::get<VideoFragmentMsg>(m.payload), t) == R::kCompleted) ++completions;
      }
      r.expire(t);
      // The sending side too.
      const VideoFragmenter frag(sources[k].bytes, sources[k].info);
      for (size_t i = 0; i < frag.fragmentCount(); ++i) (void)frag.encodeFragment(i, Header{}, out);
    }
    r.release();
    r.reset();
  }
  const auto counts = test::rtGuardCounts();
  CHECK(counts.alloc == 0);
  CHECK(counts.dealloc == 0);
  CHECK(counts.total() == 0);
  CHECK(completions > 0);
}
