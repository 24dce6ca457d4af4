// SlicedJpegDecoder: pixel-identical to JpegDecoder (rendered frames, every subsampling, a
// progressive stream), slices of any length give the same pixels as a whole-frame decode, a
// passed deadline still progresses, begin() while busy aborts, one decoder serves every size,
// hostile input is refused with JpegDecoder's statuses, and what libjpeg allocates per step.
#include <doctest/doctest.h>

#include <sys/mman.h>
#include <turbojpeg.h>
#include <unistd.h>
#include "camera_frames.hpp"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "rt_guard.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/clock.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"
#include "tele/video/sliced_jpeg_decoder.hpp"

// How doctest prints the enums in failed checks (found by argument-dependent lookup). JpegStatus's
// is defined in test_jpeg.cpp, linked into the same executable.
namespace tele::video {
doctest::String toString(JpegStatus s);
doctest::String toString(SliceStatus s) {
  return doctest::String(sliceStatusName(s));
}
}  // namespace tele::video

namespace {

using tele::video::ChromaSubsampling;
using tele::video::JpegDecoder;
using tele::video::JpegEncoder;
using tele::video::JpegStatus;
using tele::video::RgbFrame;
using tele::video::SlicedJpegDecoder;
using tele::video::SliceStatus;

constexpr int64_t kNever = std::numeric_limits<int64_t>::max();

using tele::test::encodeToVector;
using tele::test::renderedFrame;

// A progressive JPEG (JpegEncoder makes baseline only), straight from TurboJPEG.
std::vector<uint8_t> encodeProgressive(const RgbFrame& f, int quality) {
  tjhandle h = tjInitCompress();
  REQUIRE(h != nullptr);
  unsigned char* out = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(h, f.data(), f.width(), f.stride(), f.height(), TJPF_RGB, &out, &size,
                             TJSAMP_420, quality, TJFLAG_PROGRESSIVE);
  std::vector<uint8_t> jpeg;
  if (rc == 0) jpeg.assign(out, out + size);
  tjFree(out);
  tjDestroy(h);
  REQUIRE(rc == 0);
  return jpeg;
}

// Same size and the same bytes, pixel for pixel.
bool sameImage(const RgbFrame& a, const RgbFrame& b) {
  return a.width() == b.width() && a.height() == b.height() &&
         std::equal(a.bytes().begin(), a.bytes().end(), b.bytes().begin());
}

// Decodes in slices ending slice_ns after each step starts (0: a deadline always passed);
// returns the number of step() calls, the last status in `last`.
int decodeSliced(SlicedJpegDecoder& dec, std::span<const uint8_t> jpeg, RgbFrame& out,
                 int64_t slice_ns, SliceStatus& last) {
  last = SliceStatus::kError;
  if (dec.begin(jpeg, out) != JpegStatus::kOk) return 0;
  int steps = 0;
  do {
    last = dec.step(slice_ns == 0 ? 0 : tele::nowNs() + slice_ns);
    ++steps;
  } while (last == SliceStatus::kInProgress);
  return steps;
}

// Input that ends where an inaccessible page begins, so that a read past the span's end faults
// whichever library makes it (ASan does not see inside libjpeg, which is not instrumented).
class FencedInput {
 public:
  explicit FencedInput(size_t capacity) {
    page_ = static_cast<size_t>(sysconf(_SC_PAGESIZE));
    data_size_ = (capacity + page_ - 1) / page_ * page_;
    void* p = mmap(nullptr, data_size_ + page_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS,
                   -1, 0);
    REQUIRE(p != MAP_FAILED);
    base_ = static_cast<uint8_t*>(p);
    REQUIRE(mprotect(base_ + data_size_, page_, PROT_NONE) == 0);
  }
  ~FencedInput() { munmap(base_, data_size_ + page_); }
  FencedInput(const FencedInput&) = delete;
  FencedInput& operator=(const FencedInput&) = delete;

  // A copy of `bytes` whose last byte is the last readable one.
  std::span<const uint8_t> place(std::span<const uint8_t> bytes) {
    REQUIRE(bytes.size() <= data_size_);
    uint8_t* at = base_ + data_size_ - bytes.size();
    std::memcpy(at, bytes.data(), bytes.size());
    return {at, bytes.size()};
  }

 private:
  uint8_t* base_ = nullptr;
  size_t page_ = 0;
  size_t data_size_ = 0;
};

// Offset of the first SOF0/SOF2 marker's height field, or 0.
size_t sofDimensionsOffset(const std::vector<uint8_t>& jpeg) {
  for (size_t i = 2; i + 9 < jpeg.size(); ++i) {
    if (jpeg[i] == 0xFF && (jpeg[i + 1] == 0xC0 || jpeg[i + 1] == 0xC2)) return i + 5;
  }
  return 0;
}

}  // namespace

TEST_CASE("sliced jpeg: a whole-frame decode is pixel-identical to JpegDecoder") {
  JpegDecoder ref;
  SlicedJpegDecoder dec;
  RgbFrame expected(1920, 1080);
  RgbFrame out(1920, 1080);
  CHECK_FALSE(dec.busy());
  CHECK(dec.status() == JpegStatus::kOk);
  CHECK(std::string(dec.lastError()).empty());

  SUBCASE("rendered frames, every standard size, qualities 50, 90 and 95") {
    for (const auto& res : tele::SimCamera::kStandardResolutions) {
      const RgbFrame src = renderedFrame(res[0], res[1]);
      for (const int q : {50, 90, 95}) {
        CAPTURE(res[0]);
        CAPTURE(q);
        const std::vector<uint8_t> jpeg = encodeToVector(src, q);
        REQUIRE(ref.decode(jpeg, expected) == JpegStatus::kOk);
        REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);
        CHECK(out.width() == res[0]);
        CHECK(out.height() == res[1]);
        CHECK(dec.rowsDone() == res[1]);
        CHECK_FALSE(dec.busy());
        CHECK(sameImage(expected, out));
      }
    }
  }

  SUBCASE("every subsampling, and a progressive stream") {
    const RgbFrame src = renderedFrame(640, 480);
    for (const ChromaSubsampling s : {ChromaSubsampling::k444, ChromaSubsampling::k422,
                                      ChromaSubsampling::k420, ChromaSubsampling::kGray}) {
      CAPTURE(static_cast<int>(s));
      const std::vector<uint8_t> jpeg = encodeToVector(src, 85, s);
      REQUIRE(ref.decode(jpeg, expected) == JpegStatus::kOk);
      REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);
      CHECK(sameImage(expected, out));
    }
    const std::vector<uint8_t> progressive = encodeProgressive(src, 85);
    REQUIRE(ref.decode(progressive, expected) == JpegStatus::kOk);
    REQUIRE(dec.decode(progressive, out) == JpegStatus::kOk);
    CHECK(sameImage(expected, out));
    // Sliced too: the first step decodes every scan, the later ones slice the output.
    SliceStatus last = SliceStatus::kIdle;
    const int steps = decodeSliced(dec, progressive, out, 0, last);
    CHECK(last == SliceStatus::kDone);
    CHECK(steps > 100);
    CHECK(sameImage(expected, out));
  }
}

TEST_CASE("sliced jpeg: slices of any length give the whole-frame pixels") {
  const RgbFrame src = renderedFrame(1280, 720);
  const std::vector<uint8_t> jpeg = encodeToVector(src, 90);
  SlicedJpegDecoder dec;
  RgbFrame whole(1280, 720);
  REQUIRE(dec.decode(jpeg, whole) == JpegStatus::kOk);
  CHECK(dec.slices() == 0);  // a whole-frame decode is one step

  for (const int64_t slice_us : {0, 100, 500, 2000}) {
    CAPTURE(slice_us);
    RgbFrame out(1280, 720);
    std::memset(out.data(), 0xAB, out.capacityBytes());
    const uint64_t slices_before = dec.slices();
    SliceStatus last = SliceStatus::kIdle;
    const int steps = decodeSliced(dec, jpeg, out, slice_us * tele::kNsPerUs, last);
    REQUIRE(last == SliceStatus::kDone);
    CHECK(dec.status() == JpegStatus::kOk);
    CHECK(dec.slices() - slices_before == static_cast<uint64_t>(steps - 1));
    CHECK(sameImage(whole, out));
    MESSAGE("1280x720 q90 in slices of " << slice_us << " us: " << steps << " steps");
    if (slice_us == 100) CHECK(steps > 3);  // a 720p frame takes milliseconds
  }
}

TEST_CASE("sliced jpeg: a deadline already passed still progresses to the end") {
  const RgbFrame src = renderedFrame(640, 480);
  SlicedJpegDecoder dec;
  RgbFrame out(640, 480);
  for (const ChromaSubsampling s : {ChromaSubsampling::k444, ChromaSubsampling::k420}) {
    CAPTURE(static_cast<int>(s));
    const std::vector<uint8_t> jpeg = encodeToVector(src, 80, s);
    REQUIRE(dec.begin(jpeg, out) == JpegStatus::kOk);
    CHECK(dec.busy());
    CHECK(dec.rowsDone() == 0);
    int steps = 0;
    int prev_rows = 0;
    SliceStatus st = SliceStatus::kInProgress;
    while (st == SliceStatus::kInProgress && steps < 10'000) {
      st = dec.step(0);
      ++steps;
      CHECK(dec.rowsDone() > prev_rows);  // every step writes rows
      prev_rows = dec.rowsDone();
    }
    CHECK(st == SliceStatus::kDone);
    CHECK(dec.rowsDone() == 480);
    CHECK_FALSE(dec.busy());
    // One jpeg_read_scanlines call per step: a row group (1 row for 4:4:4, 2 for 4:2:0), and
    // for 4:2:0 two row groups at each 16-row boundary but the first (fancy upsampling's
    // context rows), so 480 - 29 * 2 rows in 2-row steps plus 29 4-row steps.
    CHECK(steps == (s == ChromaSubsampling::k444 ? 480 : 240 - 29));
    // Nothing left: the decoder is idle and says so.
    CHECK(dec.step(0) == SliceStatus::kIdle);
    CHECK(dec.status() == JpegStatus::kOk);
  }
}

TEST_CASE("sliced jpeg: begin() while busy aborts cleanly; one decoder for every size") {
  const RgbFrame big_src = renderedFrame(1920, 1080);
  const RgbFrame mid_src = renderedFrame(1280, 720, 4);
  const RgbFrame small_src = renderedFrame(640, 480, 5);
  const std::vector<uint8_t> big = encodeToVector(big_src, 90);
  const std::vector<uint8_t> mid = encodeToVector(mid_src, 50);
  const std::vector<uint8_t> small = encodeToVector(small_src, 95, ChromaSubsampling::k444);
  JpegDecoder ref;
  RgbFrame big_ref(1920, 1080), mid_ref(1280, 720), small_ref(640, 480);
  REQUIRE(ref.decode(big, big_ref) == JpegStatus::kOk);
  REQUIRE(ref.decode(mid, mid_ref) == JpegStatus::kOk);
  REQUIRE(ref.decode(small, small_ref) == JpegStatus::kOk);

  SlicedJpegDecoder dec;
  RgbFrame a(1920, 1080);
  RgbFrame b(1920, 1080);

  SUBCASE("begin() while busy") {
    REQUIRE(dec.begin(big, a) == JpegStatus::kOk);
    for (int i = 0; i < 10; ++i) REQUIRE(dec.step(0) == SliceStatus::kInProgress);
    CHECK(dec.busy());
    CHECK(dec.rowsDone() >= 20);
    CHECK(dec.rowsDone() <= 40);
    // A new image into another frame: the old decode is dropped, the new one starts clean.
    REQUIRE(dec.begin(small, b) == JpegStatus::kOk);
    CHECK(dec.busy());
    CHECK(dec.rowsDone() == 0);
    CHECK(dec.step(kNever) == SliceStatus::kDone);
    CHECK(sameImage(small_ref, b));
    // And the first image again, from its start.
    CHECK(dec.decode(big, a) == JpegStatus::kOk);
    CHECK(sameImage(big_ref, a));
    // A refused begin() while busy also ends the old decode.
    REQUIRE(dec.begin(mid, a) == JpegStatus::kOk);
    REQUIRE(dec.step(0) == SliceStatus::kInProgress);
    CHECK(dec.begin({}, a) == JpegStatus::kInvalidArgument);
    CHECK_FALSE(dec.busy());
    CHECK(dec.step(0) == SliceStatus::kIdle);
    CHECK(dec.status() == JpegStatus::kInvalidArgument);
    CHECK(std::string(dec.lastError()) == "empty input");
  }

  SUBCASE("abort()") {
    REQUIRE(dec.begin(mid, a) == JpegStatus::kOk);
    REQUIRE(dec.step(0) == SliceStatus::kInProgress);
    dec.abort();
    CHECK_FALSE(dec.busy());
    CHECK(dec.step(0) == SliceStatus::kIdle);
    CHECK(dec.status() == JpegStatus::kOk);
    dec.abort();  // idempotent
    CHECK(dec.decode(mid, a) == JpegStatus::kOk);
    CHECK(sameImage(mid_ref, a));
  }

  SUBCASE("sizes up and down through one decoder and one frame") {
    for (int round = 0; round < 2; ++round) {
      for (const auto* jpeg : {&small, &big, &mid, &small, &mid, &big}) {
        const RgbFrame& expected = jpeg == &big ? big_ref : jpeg == &mid ? mid_ref : small_ref;
        SliceStatus last = SliceStatus::kIdle;
        (void)decodeSliced(dec, *jpeg, a, round == 0 ? 0 : 300 * tele::kNsPerUs, last);
        CHECK(last == SliceStatus::kDone);
        CHECK(sameImage(expected, a));
      }
    }
  }
}

TEST_CASE("sliced jpeg: hostile input is refused as JpegDecoder refuses it, without crashing") {
  const RgbFrame src = renderedFrame(640, 480);
  const std::vector<uint8_t> jpeg = encodeToVector(src, 80);
  JpegDecoder ref;
  SlicedJpegDecoder dec;
  RgbFrame out(640, 480);
  RgbFrame ref_out(640, 480);

  SUBCASE("empty and foreign input") {
    CHECK(dec.decode({}, out) == JpegStatus::kInvalidArgument);
    CHECK(dec.begin({}, out) == JpegStatus::kInvalidArgument);
    CHECK(dec.step(0) == SliceStatus::kIdle);
    const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
    CHECK(dec.decode(text, out) == JpegStatus::kCorrupt);
    CHECK(std::string(dec.lastError()).find("JPEG") != std::string::npos);  // "Not a JPEG file"
    const std::vector<uint8_t> one = {0xFF};
    CHECK(dec.decode(one, out) == JpegStatus::kCorrupt);
    std::vector<uint8_t> junk(4096);
    std::mt19937 rng(1);
    for (uint8_t& b : junk) b = static_cast<uint8_t>(rng());
    CHECK(dec.decode(junk, out) == JpegStatus::kCorrupt);
    junk[0] = 0xFF;
    junk[1] = 0xD8;  // a JPEG start followed by garbage
    CHECK(dec.decode(junk, out) == JpegStatus::kCorrupt);
    CHECK_FALSE(dec.busy());
    // Only the start-of-image marker.
    const std::vector<uint8_t> soi(jpeg.begin(), jpeg.begin() + 2);
    CHECK(dec.decode(soi, out) == JpegStatus::kCorrupt);
    // The decoder still works afterwards.
    CHECK(dec.decode(jpeg, out) == JpegStatus::kOk);
  }

  SUBCASE("truncated anywhere, whole and sliced") {
    // Each cut ends at an inaccessible page: a read past its end would crash the test.
    FencedInput fence(jpeg.size());
    for (int k = 1; k < 128; ++k) {
      const size_t n = jpeg.size() * static_cast<size_t>(k) / 128;
      CAPTURE(n);
      const std::span<const uint8_t> cut = fence.place({jpeg.data(), n});
      CHECK(dec.decode(cut, out) == JpegStatus::kCorrupt);
      CHECK_FALSE(dec.busy());
      SliceStatus last = SliceStatus::kIdle;
      (void)decodeSliced(dec, cut, out, 0, last);
      CHECK(last == SliceStatus::kError);
      CHECK(dec.status() == JpegStatus::kCorrupt);
      CHECK_FALSE(dec.busy());
      CHECK(dec.step(0) == SliceStatus::kIdle);
    }
    // Missing only the end-of-image marker: the entropy decoder reads ahead for the last rows,
    // finds the end of the data instead of a marker and warns, so the last 16-row band fails.
    const std::span<const uint8_t> no_eoi = fence.place({jpeg.data(), jpeg.size() - 2});
    SliceStatus last = SliceStatus::kIdle;
    (void)decodeSliced(dec, no_eoi, out, 0, last);
    CHECK(last == SliceStatus::kError);
    CHECK(dec.status() == JpegStatus::kCorrupt);
    CHECK(dec.rowsDone() >= 480 - 32);
    CHECK(std::string(dec.lastError()) == "Premature end of JPEG file");
    CHECK(dec.decode(jpeg, out) == JpegStatus::kOk);
    CHECK(tele::video::psnrDb(src, out) > 30.0);
  }

  SUBCASE("larger than the frame, and bad dimensions") {
    RgbFrame small(320, 240);
    REQUIRE(small.setSize(100, 50));
    CHECK(dec.decode(jpeg, small) == JpegStatus::kTooLarge);
    CHECK(small.width() == 100);  // untouched
    CHECK(small.height() == 50);
    CHECK_FALSE(dec.busy());
    // A header claiming 60000 x 60000 (a decompression bomb) is refused before decoding.
    std::vector<uint8_t> bomb = jpeg;
    const size_t at = sofDimensionsOffset(bomb);
    REQUIRE(at > 0);
    bomb[at] = 0xEA;  // height 0xEA60 = 60000
    bomb[at + 1] = 0x60;
    bomb[at + 2] = 0xEA;  // width
    bomb[at + 3] = 0x60;
    CHECK(dec.begin(bomb, out) == JpegStatus::kTooLarge);
    CHECK(out.width() == 640);
    // Zero dimensions in the header.
    bomb[at] = bomb[at + 1] = bomb[at + 2] = bomb[at + 3] = 0;
    CHECK(dec.decode(bomb, out) == JpegStatus::kCorrupt);
    CHECK(ref.decode(bomb, out) == JpegStatus::kCorrupt);
  }

  SUBCASE("a flipped byte anywhere, and random damage: JpegDecoder's status and pixels") {
    std::mt19937 rng(7);
    FencedInput fence(jpeg.size());
    int ok = 0, corrupt = 0, too_large = 0, same_pixels = 0;
    for (int i = 0; i < 400; ++i) {
      std::vector<uint8_t> bad = jpeg;
      if (i < 100) {
        // One flipped byte, spread over the whole stream.
        bad[static_cast<size_t>(i) * bad.size() / 100] ^= 0xFF;
      } else {
        const int flips = 1 + static_cast<int>(rng() % 8);
        for (int k = 0; k < flips; ++k) {
          // Mostly in the headers (the first 700 bytes), sometimes anywhere.
          const size_t span = (rng() % 2 == 0) ? std::min<size_t>(700, bad.size()) : bad.size();
          bad[rng() % span] = static_cast<uint8_t>(rng());
        }
        if (rng() % 4 == 0) bad.resize(rng() % bad.size() + 1);
      }
      CAPTURE(i);
      // A fresh JpegDecoder each time, the reference that no earlier input can have touched.
      JpegDecoder fresh;
      const JpegStatus expected = fresh.decode(bad, ref_out);
      // Sliced on odd rounds, whole on even ones.
      JpegStatus s = JpegStatus::kFailed;
      const std::span<const uint8_t> fenced = fence.place(bad);
      if (i % 2 == 0) {
        s = dec.decode(fenced, out);
      } else {
        SliceStatus last = SliceStatus::kIdle;
        (void)decodeSliced(dec, fenced, out, 0, last);
        s = dec.status();
        CHECK((last == SliceStatus::kDone) == (s == JpegStatus::kOk));
      }
      CHECK(s == expected);
      CHECK_FALSE(dec.busy());
      CHECK(out.width() <= out.maxWidth());
      CHECK(out.height() <= out.maxHeight());
      if (s == JpegStatus::kOk && expected == JpegStatus::kOk) {
        CHECK(sameImage(ref_out, out));
        same_pixels += sameImage(ref_out, out);
      }
      ok += s == JpegStatus::kOk;
      corrupt += s == JpegStatus::kCorrupt;
      too_large += s == JpegStatus::kTooLarge;
    }
    // JPEG has no checksum: damage inside the entropy-coded data can decode to wrong pixels.
    MESSAGE("damage: " << ok << " decoded (" << same_pixels << " as JpegDecoder), " << corrupt
                       << " corrupt, " << too_large << " too large");
    CHECK(corrupt > 100);
  }
}

TEST_CASE("sliced jpeg: a damaged header does not spoil the decodes after it") {
  const RgbFrame src = renderedFrame(640, 480);
  const std::vector<uint8_t> jpeg = encodeToVector(src, 80);
  JpegDecoder ref;
  RgbFrame expected(640, 480);
  REQUIRE(ref.decode(jpeg, expected) == JpegStatus::kOk);
  // A Huffman table segment whose length field is 1 (shorter than the field itself).
  std::vector<uint8_t> bad = jpeg;
  size_t dht = 0;
  for (size_t i = 2; i + 3 < bad.size(); ++i) {
    if (bad[i] == 0xFF && bad[i + 1] == 0xC4) {
      dht = i;
      break;
    }
  }
  REQUIRE(dht > 0);
  bad[dht + 2] = 0;
  bad[dht + 3] = 1;
  SlicedJpegDecoder dec;
  RgbFrame out(640, 480);
  for (int round = 0; round < 3; ++round) {
    CHECK(dec.begin(bad, out) == JpegStatus::kCorrupt);
    CHECK(std::string(dec.lastError()) == "Bogus marker length");
    // libjpeg is back at its start state: the intact stream decodes as if nothing happened.
    CHECK(dec.decode(jpeg, out) == JpegStatus::kOk);
    CHECK(sameImage(expected, out));
  }
  // The TurboJPEG decoder too (TurboJPEG 2.1 leaves its handle mid-header after this error;
  // JpegDecoder replaces the handle).
  for (int round = 0; round < 3; ++round) {
    CHECK(ref.decode(bad, out) == JpegStatus::kCorrupt);
    CHECK(std::string(ref.lastError()) == "Bogus marker length");
    CHECK(ref.decode(jpeg, out) == JpegStatus::kOk);
    CHECK(sameImage(expected, out));
  }
}

TEST_CASE("sliced jpeg: libjpeg's allocations per begin and per step, counted" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  const RgbFrame src = renderedFrame(1280, 720);
  const std::vector<uint8_t> jpeg = encodeToVector(src, 90);
  SlicedJpegDecoder dec;
  RgbFrame out(1280, 720);
  REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);  // warm-up

  auto counted = [](auto&& fn) {
    tele::test::rtGuardReset();
    {
      tele::test::RtSection rt;
      fn();
    }
    return tele::test::rtGuardCounts();
  };

  for (int round = 0; round < 3; ++round) {
    CAPTURE(round);
    const tele::test::RtGuardCounts b =
        counted([&] { CHECK(dec.begin(jpeg, out) == JpegStatus::kOk); });
    SliceStatus st = SliceStatus::kIdle;
    const tele::test::RtGuardCounts first = counted([&] { st = dec.step(0); });
    REQUIRE(st == SliceStatus::kInProgress);
    // Every step between the first and the last: 358 of them for 720p 4:2:0.
    tele::test::RtGuardCounts middle;
    int middle_steps = 0;
    tele::test::RtGuardCounts last;
    while (st == SliceStatus::kInProgress) {
      const tele::test::RtGuardCounts c = counted([&] { st = dec.step(0); });
      if (st == SliceStatus::kInProgress) {
        middle.alloc += c.alloc;
        middle.dealloc += c.dealloc;
        middle.lock += c.lock;
        middle.wait += c.wait;
        middle.io += c.io;
        ++middle_steps;
      } else {
        last = c;
      }
    }
    REQUIRE(st == SliceStatus::kDone);
    if (round == 0) {
      MESSAGE("libjpeg per 1280x720 frame: begin "
              << b.alloc << " mallocs; first step " << first.alloc << " mallocs; " << middle_steps
              << " middle steps " << middle.total() << " calls in all; last step " << last.dealloc
              << " frees");
    }
    // The header's tables, then jpeg_start_decompress's working memory, all freed at the end.
    CHECK(b.alloc > 0);
    CHECK(b.dealloc == 0);
    CHECK(first.alloc > 0);
    CHECK(first.dealloc == 0);
    CHECK(middle.total() == 0);
    CHECK(last.alloc == 0);
    CHECK(last.dealloc == b.alloc + first.alloc);
    CHECK(b.lock + b.wait + b.io + first.lock + first.wait + first.io == 0);
    CHECK(last.lock + last.wait + last.io == 0);
  }

  // A whole-frame decode against bare tjDecompress2 (which also mallocs its row pointers).
  tjhandle raw = tjInitDecompress();
  REQUIRE(raw != nullptr);
  std::vector<uint8_t> raw_out(1280 * 720 * 3);
  auto rawDecode = [&] {
    (void)tjDecompress2(raw, jpeg.data(), jpeg.size(), raw_out.data(), 1280, 1280 * 3, 720,
                        TJPF_RGB, 0);
  };
  rawDecode();
  const tele::test::RtGuardCounts whole =
      counted([&] { CHECK(dec.decode(jpeg, out) == JpegStatus::kOk); });
  const tele::test::RtGuardCounts bare = counted(rawDecode);
  tjDestroy(raw);
  MESSAGE("whole 1280x720 frame: SlicedJpegDecoder " << whole.alloc << " mallocs, tjDecompress2 "
                                                     << bare.alloc << " mallocs");
  CHECK(whole.alloc == whole.dealloc);
  CHECK(whole.alloc <= bare.alloc);
  CHECK(std::equal(raw_out.begin(), raw_out.end(), out.bytes().begin()));

  // Aborting mid-frame gives back everything the image took.
  const tele::test::RtGuardCounts partial = counted([&] {
    CHECK(dec.begin(jpeg, out) == JpegStatus::kOk);
    CHECK(dec.step(0) == SliceStatus::kInProgress);
    dec.abort();
  });
  CHECK(partial.alloc > 0);
  CHECK(partial.alloc == partial.dealloc);

  // Refusals: empty input before libjpeg runs (nothing at all); too large after the header read
  // (its tables, given back), frame untouched.
  RgbFrame small(64, 64);
  const tele::test::RtGuardCounts empty =
      counted([&] { CHECK(dec.begin({}, out) == JpegStatus::kInvalidArgument); });
  CHECK(empty.total() == 0);
  const tele::test::RtGuardCounts too_large =
      counted([&] { CHECK(dec.begin(jpeg, small) == JpegStatus::kTooLarge); });
  CHECK(too_large.alloc == too_large.dealloc);
  CHECK(small.width() == 64);
}
