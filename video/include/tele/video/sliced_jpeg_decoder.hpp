// Time-sliced JPEG decoder for the master's camera stream, on libjpeg-turbo's libjpeg API: it
// decodes one frame in slices of scanlines, each slice ending at a deadline, so that a thread can
// run the 1 kHz haptic loop between slices (the master's single-thread mode), or yield the CPU
// between them (sched_yield on the multi-thread decode thread). decode() does a whole frame at
// once.
//
// The output is JpegDecoder::decode's, byte for byte: the same libjpeg-turbo with tjDecompress2's
// parameters (accurate integer DCT, fancy upsampling, RGB), stopping at the first libjpeg warning
// and at 500 progressive scans (as TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS). Input is hostile:
// nothing is read outside its span, and whatever libjpeg finds truncated or damaged is refused as
// kCorrupt (JPEG has no checksum: damage inside the entropy-coded data can still decode to wrong
// pixels). Every error returns libjpeg to its start state, so a damaged stream never spoils the
// next one.
//
// Real-time: step() is bounded but not allocation-free. For each image libjpeg mallocs in begin()
// (1 block: the header's tables) and in the first step() (6 for 720p 4:2:0:
// jpeg_start_decompress's working memory), and frees them all in the last step() (or abort());
// the steps in between make no allocation, lock or I/O (test_video counts them). A step returns
// within one jpeg_read_scanlines call of its deadline: most calls take 1-2 µs (upsampling and
// colour conversion of 1-4 rows), but every 16 rows (8 for 4:4:4) one also decodes the next band,
// up to about 50 µs at 720p q50 and 160 µs at 1080p q95 (p99, decode_bench on a 2 vCPU Zen 4 VM),
// so keep that margin before the deadline that matters. The first step also runs
// jpeg_start_decompress (20-70 µs with its first band), which for a progressive JPEG decodes
// every scan at once (the camera's encoder never makes those).
//
//   tele::video::SlicedJpegDecoder dec;           // set-up: allocates libjpeg's state
//   tele::video::RgbFrame frame(1920, 1080);
//   if (dec.begin(jpeg, frame) == tele::video::JpegStatus::kOk) {
//     while (dec.step(tele::nowNs() + 500 * tele::kNsPerUs) ==
//            tele::video::SliceStatus::kInProgress) {
//       serviceHapticLoop();                      // between slices
//     }
//   }
//   if (dec.status() == tele::video::JpegStatus::kOk) show(frame);
#pragma once

#include <cstdint>
#include <memory>
#include <span>

#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"

namespace tele::video {

enum class SliceStatus : uint8_t {
  kIdle,        // nothing begun (or it already finished, failed or was aborted)
  kInProgress,  // rows are left: call step() again
  kDone,        // the whole image is in the frame
  kError,       // refused or failed: status() says why, the frame must not be shown
};

[[nodiscard]] const char* sliceStatusName(SliceStatus s) noexcept;

// One decode at a time, from one thread at a time. Not copyable nor movable (libjpeg keeps
// pointers into it).
class SlicedJpegDecoder {
 public:
  // Creates libjpeg's decompressor (jpeg_create_decompress) once. Throws tele::Error when libjpeg
  // cannot be initialised. Set-up only: allocates.
  SlicedJpegDecoder();
  ~SlicedJpegDecoder();
  SlicedJpegDecoder(const SlicedJpegDecoder&) = delete;
  SlicedJpegDecoder& operator=(const SlicedJpegDecoder&) = delete;

  // Starts decoding `jpeg` into `frame`: reads the header only. Both must stay valid and
  // unchanged until step() returns kDone or kError, abort() or the next begin(). The frame takes
  // the image's size; kTooLarge (frame untouched) when that exceeds the frame's capacity,
  // kInvalidArgument for empty input, kCorrupt for a damaged header, kOk when started. Aborts any
  // decode in progress first. Bounded (header parsing); libjpeg mallocs the header's tables.
  JpegStatus begin(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept;

  // Decodes scanlines until the image is done or nowNs() >= deadline_ns (CLOCK_MONOTONIC ns, as
  // tele::nowNs()); always makes progress, at least one libjpeg row group per call, so a deadline
  // already passed still advances. kDone when the whole image is in the frame, kInProgress when
  // rows are left, kError on damage (status() tells which JpegStatus), kIdle (status()
  // unchanged) when nothing is begun. Bounded; allocates only in the first step of an image (see
  // the header comment), frees in the last.
  SliceStatus step(int64_t deadline_ns) noexcept;

  // Whole frame: begin() + step(INT64_MAX), with the statuses of JpegDecoder::decode (the frame's
  // pixels are partly written after kCorrupt and must not be shown). Not for the 1 kHz loops.
  JpegStatus decode(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept;

  // Drops the decode in progress, if any, and frees libjpeg's per-image memory (free() calls).
  // The frame keeps whatever rows were written. status() is unchanged.
  void abort() noexcept;

  // Begun and neither done, failed nor aborted. Real-time safe.
  [[nodiscard]] bool busy() const noexcept { return phase_ != Phase::kIdle; }
  // Of the last begin() or step(): kOk while in progress and when done. Real-time safe.
  [[nodiscard]] JpegStatus status() const noexcept { return status_; }
  // Scanlines of the current (or last) image written into the frame so far. Real-time safe.
  [[nodiscard]] int rowsDone() const noexcept { return rows_done_; }
  // step() calls that returned kInProgress, since construction (for the metrics). Real-time safe.
  [[nodiscard]] uint64_t slices() const noexcept { return slices_; }
  // Message of the last refusal or libjpeg error; "" before any. Real-time safe.
  [[nodiscard]] const char* lastError() const noexcept { return last_error_; }

 private:
  struct Impl;  // libjpeg's structures: jpeglib.h stays out of this header
  enum class Phase : uint8_t {
    kIdle,
    kHeaderRead,  // begin() done, jpeg_start_decompress not yet called
    kScanning,    // between jpeg_start_decompress and jpeg_finish_decompress
  };

  // Ends the decode with `s` after a libjpeg error or a refusal.
  SliceStatus fail(JpegStatus s, const char* message) noexcept;

  std::unique_ptr<Impl> impl_;
  RgbFrame* frame_ = nullptr;
  Phase phase_ = Phase::kIdle;
  JpegStatus status_ = JpegStatus::kOk;
  int rows_done_ = 0;
  uint64_t slices_ = 0;
  const char* last_error_ = "";
};

}  // namespace tele::video
