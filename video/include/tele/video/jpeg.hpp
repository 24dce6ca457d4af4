// JPEG codec for the camera stream, on TurboJPEG (libjpeg-turbo): RgbFrame -> JPEG bytes on the
// slave, JPEG bytes -> RgbFrame on the master.
//
// Both sides allocate everything at construction: the encoder its TurboJPEG handle and an output
// buffer of tjBufSize() for the largest image and subsampling (written with TJFLAG_NOREALLOC, so
// it never moves); the decoder its handle, writing into the caller's preallocated RgbFrame. The
// decoder takes hostile input: anything that is not a complete, valid JPEG, or whose size exceeds
// the frame's capacity, is refused with a status, and it never reads outside the input span.
//
// Real-time: tele's code here allocates nothing per frame, but libjpeg-turbo 2.1 itself mallocs
// and frees its per-image working memory inside every call (test_video counts them: about 9 per
// compress, 1 per header read, 8 per decompress). Run the codec on a camera/video thread, never on
// the 1 kHz control or haptic loops.
//
//   tele::video::JpegEncoder enc({.max_width = 1280, .max_height = 720, .quality = 90});
//   tele::video::JpegEncodeResult r = enc.encode(frame);   // r.bytes views enc's buffer
//   tele::video::JpegDecoder dec;
//   tele::video::RgbFrame out(1280, 720);
//   if (dec.decode(r.bytes, out) == tele::video::JpegStatus::kOk) show(out);
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "tele/video/frame.hpp"

namespace tele::video {

enum class ChromaSubsampling : uint8_t {
  k444,    // no chroma subsampling
  k422,    // chroma halved horizontally
  k420,    // chroma halved both ways (the default: what cameras and browsers use)
  kGray,   // luminance only
  kOther,  // anything else a decoded header may report (4:4:0, 4:1:1, ...)
};

enum class JpegStatus : uint8_t {
  kOk,
  kInvalidArgument,  // empty input or image, bad stride, quality outside 1..100
  kTooLarge,         // image larger than the encoder's maximum or the frame's capacity
  kCorrupt,          // not a JPEG, truncated or damaged (a TurboJPEG error or warning)
  kFailed,           // TurboJPEG failed otherwise (see lastError())
};

[[nodiscard]] const char* jpegStatusName(JpegStatus s) noexcept;

struct JpegEncoderConfig {
  int max_width = 1920;
  int max_height = 1080;
  int quality = 90;  // 1..100
  ChromaSubsampling subsampling = ChromaSubsampling::k420;
  bool fast_dct = false;  // TJFLAG_FASTDCT: faster, slightly less accurate
};

struct JpegEncodeResult {
  JpegStatus status = JpegStatus::kFailed;
  std::span<const uint8_t>
      bytes;  // the JPEG, valid until the encoder's next encode(); empty on error
};

class JpegEncoder {
 public:
  // Creates the TurboJPEG handle and the output buffer. Throws tele::Error on a bad config or
  // when TurboJPEG cannot be initialised.
  explicit JpegEncoder(const JpegEncoderConfig& config = {});
  ~JpegEncoder();
  JpegEncoder(const JpegEncoder&) = delete;
  JpegEncoder& operator=(const JpegEncoder&) = delete;

  // 1..100; false (and unchanged) outside. Takes effect at the next encode().
  bool setQuality(int quality) noexcept;
  // Any of k444, k422, k420, kGray (false for kOther); the buffer fits all of them.
  bool setSubsampling(ChromaSubsampling s) noexcept;
  [[nodiscard]] int quality() const noexcept { return config_.quality; }
  [[nodiscard]] ChromaSubsampling subsampling() const noexcept { return config_.subsampling; }
  [[nodiscard]] int maxWidth() const noexcept { return config_.max_width; }
  [[nodiscard]] int maxHeight() const noexcept { return config_.max_height; }
  // Size of the preallocated output buffer (worst case for the maximum image).
  [[nodiscard]] size_t capacityBytes() const noexcept { return capacity_; }

  // Encodes the frame's current image. No allocation by tele; TurboJPEG allocates inside (see
  // the header comment).
  JpegEncodeResult encode(const RgbFrame& frame) noexcept;
  // Encodes width x height RGB pixels whose rows are stride_bytes apart.
  JpegEncodeResult encode(const uint8_t* rgb, int width, int height, int stride_bytes) noexcept;
  // TurboJPEG's message for the last failure.
  [[nodiscard]] const char* lastError() const noexcept;

 private:
  JpegEncoderConfig config_;
  void* handle_ = nullptr;     // tjhandle
  uint8_t* buffer_ = nullptr;  // tjAlloc'd, capacity_ bytes
  size_t capacity_ = 0;
};

struct JpegHeader {
  int width = 0;
  int height = 0;
  ChromaSubsampling subsampling = ChromaSubsampling::k420;
};

class JpegDecoder {
 public:
  // Creates the TurboJPEG handle. Throws tele::Error when TurboJPEG cannot be initialised.
  JpegDecoder();
  ~JpegDecoder();
  JpegDecoder(const JpegDecoder&) = delete;
  JpegDecoder& operator=(const JpegDecoder&) = delete;

  // Reads the image size and subsampling without decoding.
  JpegStatus readHeader(std::span<const uint8_t> jpeg, JpegHeader& out) noexcept;
  // Decodes into `frame`, which takes the image's size; kTooLarge (frame untouched) when it
  // exceeds the frame's capacity, kCorrupt on any damage (the frame's pixels are then partly
  // written and must not be shown). Stops at the first warning; progressive scans are limited.
  // No allocation by tele; TurboJPEG allocates inside (see the header comment).
  JpegStatus decode(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept;
  [[nodiscard]] const char* lastError() const noexcept;

 private:
  // After a failure: saves TurboJPEG's message and replaces the handle (see jpeg.cpp).
  void resetAfterError() noexcept;

  void* handle_ = nullptr;  // tjhandle
  char last_error_[200] = "";
};

}  // namespace tele::video
