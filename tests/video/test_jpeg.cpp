// The TurboJPEG codec: round trips of rendered camera frames, size against quality and
// subsampling, hostile input (corrupt, truncated, oversized) refused without crashing, and what
// allocates per frame.
#include <doctest/doctest.h>

#include <turbojpeg.h>
#include "camera_frames.hpp"

#include <algorithm>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "rt_guard.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/error.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"

// How doctest prints the enums in failed checks (found by argument-dependent lookup).
namespace tele::video {
doctest::String toString(JpegStatus s) {
  return doctest::String(jpegStatusName(s));
}
doctest::String toString(ChromaSubsampling s) {
  return doctest::toString(static_cast<int>(s));
}
}  // namespace tele::video

namespace {

using tele::video::ChromaSubsampling;
using tele::video::JpegDecoder;
using tele::video::JpegEncoder;
using tele::video::JpegEncoderConfig;
using tele::video::JpegHeader;
using tele::video::JpegStatus;
using tele::video::RgbFrame;

using tele::test::encodeToVector;
using tele::test::renderedFrame;

// Offset of the first SOF0/SOF2 marker's height field, or 0.
size_t sofDimensionsOffset(const std::vector<uint8_t>& jpeg) {
  for (size_t i = 2; i + 9 < jpeg.size(); ++i) {
    if (jpeg[i] == 0xFF && (jpeg[i + 1] == 0xC0 || jpeg[i + 1] == 0xC2)) return i + 5;
  }
  return 0;
}

}  // namespace

TEST_CASE("jpeg: a rendered frame survives the round trip at quality 90") {
  for (const auto& res : tele::SimCamera::kStandardResolutions) {
    CAPTURE(res[0]);
    const RgbFrame src = renderedFrame(res[0], res[1]);
    const std::vector<uint8_t> jpeg = encodeToVector(src, 90);
    CHECK(jpeg.size() > 1000);
    CHECK(jpeg[0] == 0xFF);
    CHECK(jpeg[1] == 0xD8);

    JpegDecoder dec;
    JpegHeader h;
    REQUIRE(dec.readHeader(jpeg, h) == JpegStatus::kOk);
    CHECK(h.width == res[0]);
    CHECK(h.height == res[1]);
    CHECK(h.subsampling == ChromaSubsampling::k420);

    RgbFrame out(1920, 1080);  // larger than the image: it takes the image's size
    REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);
    CHECK(out.width() == res[0]);
    CHECK(out.height() == res[1]);
    CHECK(out.stride() == res[0] * 3);
    const double psnr = tele::video::psnrDb(src, out);
    MESSAGE(res[0] << "x" << res[1] << " q90: " << jpeg.size() << " bytes, PSNR " << psnr << " dB");
    CHECK(psnr > 32.0);  // measured 34-36 dB (4:2:0 chroma, sigma-2 sensor noise)
  }
}

TEST_CASE("jpeg: size grows with quality, and with less chroma subsampling") {
  const RgbFrame src = renderedFrame(1280, 720);
  size_t prev = 0;
  double prev_psnr = 0.0;
  JpegDecoder dec;
  RgbFrame out(1280, 720);
  for (const int q : {10, 30, 50, 70, 90, 95, 100}) {
    const std::vector<uint8_t> jpeg = encodeToVector(src, q);
    REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);
    const double psnr = tele::video::psnrDb(src, out);
    CAPTURE(q);
    CHECK(jpeg.size() > prev);
    CHECK(psnr > prev_psnr);
    prev = jpeg.size();
    prev_psnr = psnr;
  }
  const size_t s444 = encodeToVector(src, 90, ChromaSubsampling::k444).size();
  const size_t s422 = encodeToVector(src, 90, ChromaSubsampling::k422).size();
  const size_t s420 = encodeToVector(src, 90, ChromaSubsampling::k420).size();
  const size_t gray = encodeToVector(src, 90, ChromaSubsampling::kGray).size();
  CHECK(s444 > s422);
  CHECK(s422 > s420);
  CHECK(s420 > gray);
  JpegHeader h;
  REQUIRE(dec.readHeader(encodeToVector(src, 90, ChromaSubsampling::k444), h) == JpegStatus::kOk);
  CHECK(h.subsampling == ChromaSubsampling::k444);
}

TEST_CASE("jpeg: encoder settings and argument checks") {
  CHECK_THROWS_AS(JpegEncoder({.max_width = 0, .max_height = 10}), tele::Error);
  CHECK_THROWS_AS(JpegEncoder({.quality = 0}), tele::Error);
  CHECK_THROWS_AS(JpegEncoder({.subsampling = ChromaSubsampling::kOther}), tele::Error);

  JpegEncoder enc({.max_width = 640, .max_height = 480});
  CHECK(enc.quality() == 90);
  CHECK(enc.subsampling() == ChromaSubsampling::k420);
  CHECK(enc.capacityBytes() >= tjBufSize(640, 480, TJSAMP_444));
  CHECK_FALSE(enc.setQuality(0));
  CHECK_FALSE(enc.setQuality(101));
  CHECK(enc.quality() == 90);
  CHECK(enc.setQuality(1));
  CHECK(enc.setQuality(100));
  CHECK_FALSE(enc.setSubsampling(ChromaSubsampling::kOther));
  CHECK(enc.setSubsampling(ChromaSubsampling::k444));

  const RgbFrame big = renderedFrame(1280, 720);
  CHECK(enc.encode(big).status == JpegStatus::kTooLarge);
  CHECK(enc.encode(big.data(), 640, 481, 640 * 3).status == JpegStatus::kTooLarge);
  CHECK(enc.encode(nullptr, 640, 480, 640 * 3).status == JpegStatus::kInvalidArgument);
  CHECK(enc.encode(big.data(), 640, 480, 100).status == JpegStatus::kInvalidArgument);
  CHECK(enc.encode(big.data(), 0, 480, 640 * 3).status == JpegStatus::kInvalidArgument);
  CHECK(enc.encode(RgbFrame{}).status == JpegStatus::kInvalidArgument);
  // A sub-image through the stride of a larger one, at the worst-case settings (4:4:4, q100,
  // noise everywhere): the preallocated buffer always fits.
  std::vector<uint8_t> noise(640 * 480 * 3);
  std::mt19937 rng(5);
  for (uint8_t& b : noise) b = static_cast<uint8_t>(rng());
  const tele::video::JpegEncodeResult worst = enc.encode(noise.data(), 640, 480, 640 * 3);
  REQUIRE(worst.status == JpegStatus::kOk);
  CHECK(worst.bytes.size() <= enc.capacityBytes());
  const tele::video::JpegEncodeResult sub = enc.encode(big.data(), 640, 480, big.stride());
  REQUIRE(sub.status == JpegStatus::kOk);
  JpegHeader h;
  JpegDecoder dec;
  REQUIRE(dec.readHeader(sub.bytes, h) == JpegStatus::kOk);
  CHECK(h.width == 640);
  CHECK(h.height == 480);
  CHECK(std::string(tele::video::jpegStatusName(JpegStatus::kCorrupt)) == "corrupt");
}

TEST_CASE("jpeg: corrupt, truncated and oversized input is refused without crashing") {
  const RgbFrame src = renderedFrame(640, 480);
  const std::vector<uint8_t> jpeg = encodeToVector(src, 80);
  JpegDecoder dec;
  RgbFrame out(640, 480);

  SUBCASE("empty and foreign input") {
    CHECK(dec.decode({}, out) == JpegStatus::kInvalidArgument);
    const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
    CHECK(dec.decode(text, out) == JpegStatus::kCorrupt);
    std::vector<uint8_t> junk(4096);
    std::mt19937 rng(1);
    for (uint8_t& b : junk) b = static_cast<uint8_t>(rng());
    CHECK(dec.decode(junk, out) == JpegStatus::kCorrupt);
    junk[0] = 0xFF;
    junk[1] = 0xD8;  // a JPEG start followed by garbage
    CHECK(dec.decode(junk, out) == JpegStatus::kCorrupt);
    JpegHeader h;
    CHECK(dec.readHeader(junk, h) == JpegStatus::kCorrupt);
    CHECK(std::string(dec.lastError()).size() > 0);
  }

  SUBCASE("truncated anywhere") {
    for (int k = 1; k < 64; ++k) {
      const size_t n = jpeg.size() * static_cast<size_t>(k) / 64;
      CAPTURE(n);
      const std::vector<uint8_t> cut(jpeg.begin(), jpeg.begin() + static_cast<std::ptrdiff_t>(n));
      CHECK(dec.decode(cut, out) == JpegStatus::kCorrupt);
    }
    // Missing only the end-of-image marker.
    const std::vector<uint8_t> no_eoi(jpeg.begin(), jpeg.end() - 2);
    CHECK(dec.decode(no_eoi, out) == JpegStatus::kCorrupt);
    // The intact stream still decodes with the same decoder.
    CHECK(dec.decode(jpeg, out) == JpegStatus::kOk);
    CHECK(tele::video::psnrDb(src, out) > 30.0);
  }

  SUBCASE("larger than the frame") {
    RgbFrame small(320, 240);
    REQUIRE(small.setSize(100, 50));
    CHECK(dec.decode(jpeg, small) == JpegStatus::kTooLarge);
    CHECK(small.width() == 100);  // untouched
    CHECK(small.height() == 50);
    // A header claiming 60000 x 60000 (a decompression bomb) is refused before decoding.
    std::vector<uint8_t> bomb = jpeg;
    const size_t at = sofDimensionsOffset(bomb);
    REQUIRE(at > 0);
    bomb[at] = 0xEA;  // height 0xEA60 = 60000
    bomb[at + 1] = 0x60;
    bomb[at + 2] = 0xEA;  // width
    bomb[at + 3] = 0x60;
    JpegHeader h;
    REQUIRE(dec.readHeader(bomb, h) == JpegStatus::kOk);
    CHECK(h.width == 60000);
    CHECK(dec.decode(bomb, out) == JpegStatus::kTooLarge);
    // Zero dimensions in the header.
    bomb[at] = bomb[at + 1] = bomb[at + 2] = bomb[at + 3] = 0;
    CHECK(dec.decode(bomb, out) == JpegStatus::kCorrupt);
  }

  SUBCASE("random damage never crashes nor overruns the frame") {
    std::mt19937 rng(7);
    int ok = 0, corrupt = 0, too_large = 0;
    for (int i = 0; i < 300; ++i) {
      std::vector<uint8_t> bad = jpeg;
      const int flips = 1 + static_cast<int>(rng() % 8);
      for (int k = 0; k < flips; ++k) {
        // Mostly in the headers (the first 700 bytes), sometimes anywhere.
        const size_t span = (rng() % 2 == 0) ? std::min<size_t>(700, bad.size()) : bad.size();
        bad[rng() % span] = static_cast<uint8_t>(rng());
      }
      if (rng() % 4 == 0) bad.resize(rng() % bad.size() + 1);
      const JpegStatus s = dec.decode(bad, out);
      CHECK((s == JpegStatus::kOk || s == JpegStatus::kCorrupt || s == JpegStatus::kTooLarge));
      CHECK(out.width() <= out.maxWidth());
      CHECK(out.height() <= out.maxHeight());
      ok += s == JpegStatus::kOk;
      corrupt += s == JpegStatus::kCorrupt;
      too_large += s == JpegStatus::kTooLarge;
    }
    // JPEG has no checksum: damage inside the entropy-coded data can decode to wrong pixels.
    MESSAGE("random damage: " << ok << " decoded, " << corrupt << " corrupt, " << too_large
                              << " too large");
    CHECK(corrupt > 100);
  }
}

TEST_CASE("jpeg: no allocation by tele per frame; TurboJPEG's own allocations counted" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  const RgbFrame src = renderedFrame(1280, 720);
  JpegEncoder enc({.max_width = 1280, .max_height = 720, .quality = 90});
  JpegDecoder dec;
  RgbFrame out(1280, 720);
  // Warm-up: TurboJPEG's first calls set up state of their own.
  const tele::video::JpegEncodeResult first = enc.encode(src);
  REQUIRE(first.status == JpegStatus::kOk);
  const uint8_t* const buffer = first.bytes.data();
  const std::vector<uint8_t> jpeg(first.bytes.begin(), first.bytes.end());
  REQUIRE(dec.decode(jpeg, out) == JpegStatus::kOk);

  auto counted = [](auto&& fn) {
    tele::test::rtGuardReset();
    {
      tele::test::RtSection rt;
      fn();
    }
    return tele::test::rtGuardCounts();
  };

  // Our wrappers against the bare TurboJPEG calls they make, with the same settings: the same
  // number of allocations, so tele adds none.
  tjhandle raw_c = tjInitCompress();
  tjhandle raw_d = tjInitDecompress();
  REQUIRE(raw_c != nullptr);
  REQUIRE(raw_d != nullptr);
  std::vector<uint8_t> raw_buf(enc.capacityBytes());
  std::vector<uint8_t> raw_out(1280 * 720 * 3);
  auto rawEncode = [&] {
    unsigned char* p = raw_buf.data();
    unsigned long size = raw_buf.size();
    (void)tjCompress2(raw_c, src.data(), 1280, src.stride(), 720, TJPF_RGB, &p, &size, TJSAMP_420,
                      90, TJFLAG_NOREALLOC);
  };
  auto rawDecode = [&] {
    int w = 0, h = 0, ss = 0, cs = 0;
    (void)tjDecompressHeader3(raw_d, jpeg.data(), jpeg.size(), &w, &h, &ss, &cs);
    (void)tjDecompress2(raw_d, jpeg.data(), jpeg.size(), raw_out.data(), w, w * 3, h, TJPF_RGB,
                        TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS);
  };
  rawEncode();
  rawDecode();

  for (int round = 0; round < 3; ++round) {
    const tele::test::RtGuardCounts e = counted([&] {
      const tele::video::JpegEncodeResult r = enc.encode(src);
      CHECK(r.status == JpegStatus::kOk);
      CHECK(r.bytes.data() == buffer);  // the preallocated buffer, never replaced
    });
    const tele::test::RtGuardCounts re = counted(rawEncode);
    const tele::test::RtGuardCounts d =
        counted([&] { CHECK(dec.decode(jpeg, out) == JpegStatus::kOk); });
    const tele::test::RtGuardCounts rd = counted(rawDecode);
    if (round == 0) {
      MESSAGE("libjpeg-turbo per 1280x720 frame: encode "
              << e.alloc << " mallocs / " << e.dealloc << " frees, decode " << d.alloc
              << " mallocs / " << d.dealloc << " frees");
    }
    CHECK(e.alloc == re.alloc);
    CHECK(e.dealloc == re.dealloc);
    CHECK(d.alloc == rd.alloc);
    CHECK(d.dealloc == rd.dealloc);
    // What libjpeg-turbo takes inside a call it gives back before returning.
    CHECK(e.alloc == e.dealloc);
    CHECK(d.alloc == d.dealloc);
    CHECK(e.lock + e.wait + e.io == 0);
    CHECK(d.lock + d.wait + d.io == 0);
  }
  tjDestroy(raw_c);
  tjDestroy(raw_d);

  // Refusals return before TurboJPEG runs: nothing allocates at all.
  RgbFrame small(64, 64);
  const std::vector<uint8_t> empty;
  const tele::test::RtGuardCounts refused = counted([&] {
    CHECK(enc.encode(nullptr, 10, 10, 30).status == JpegStatus::kInvalidArgument);
    CHECK(dec.decode(empty, out) == JpegStatus::kInvalidArgument);
  });
  CHECK(refused.total() == 0);
  // The header read for the size check is TurboJPEG's (one malloc in 2.1); the refusal itself
  // adds nothing, and the frame stays as it was.
  const tele::test::RtGuardCounts too_large =
      counted([&] { CHECK(dec.decode(jpeg, small) == JpegStatus::kTooLarge); });
  CHECK(too_large.alloc == too_large.dealloc);
  CHECK(small.width() == 64);
}
