#include "tele/video/jpeg.hpp"

#include <cstdio>

#include <turbojpeg.h>

#include <string>

#include "tele/core/error.hpp"

namespace tele::video {
namespace {

// Decoder flags: stop at the first warning (a truncated or damaged stream is refused, not shown
// half grey), and bound the scans of progressive JPEGs (a denial-of-service guard).
#ifdef TJFLAG_LIMITSCANS
constexpr int kDecodeFlags = TJFLAG_STOPONWARNING | TJFLAG_LIMITSCANS;
#else
constexpr int kDecodeFlags = TJFLAG_STOPONWARNING;
#endif

int toTj(ChromaSubsampling s) noexcept {
  switch (s) {
    case ChromaSubsampling::k444: return TJSAMP_444;
    case ChromaSubsampling::k422: return TJSAMP_422;
    case ChromaSubsampling::k420: return TJSAMP_420;
    case ChromaSubsampling::kGray: return TJSAMP_GRAY;
    case ChromaSubsampling::kOther: break;
  }
  return -1;
}

ChromaSubsampling fromTj(int s) noexcept {
  switch (s) {
    case TJSAMP_444: return ChromaSubsampling::k444;
    case TJSAMP_422: return ChromaSubsampling::k422;
    case TJSAMP_420: return ChromaSubsampling::k420;
    case TJSAMP_GRAY: return ChromaSubsampling::kGray;
    default: return ChromaSubsampling::kOther;
  }
}

}  // namespace

const char* jpegStatusName(JpegStatus s) noexcept {
  switch (s) {
    case JpegStatus::kOk: return "ok";
    case JpegStatus::kInvalidArgument: return "invalid argument";
    case JpegStatus::kTooLarge: return "too large";
    case JpegStatus::kCorrupt: return "corrupt";
    case JpegStatus::kFailed: return "failed";
  }
  return "unknown";
}

JpegEncoder::JpegEncoder(const JpegEncoderConfig& config) : config_(config) {
  if (config.max_width <= 0 || config.max_height <= 0 || config.max_width > 16384 ||
      config.max_height > 16384) {
    throw Error("JpegEncoder: bad maximum size " + std::to_string(config.max_width) + "x" +
                std::to_string(config.max_height));
  }
  if (config.quality < 1 || config.quality > 100) {
    throw Error("JpegEncoder: quality " + std::to_string(config.quality) + " outside 1..100");
  }
  if (toTj(config.subsampling) < 0) throw Error("JpegEncoder: unsupported subsampling");
  // Worst case over every subsampling setSubsampling() accepts, so switching never overflows.
  unsigned long capacity = 0;
  for (const int s : {TJSAMP_444, TJSAMP_422, TJSAMP_420, TJSAMP_GRAY}) {
    const unsigned long n = tjBufSize(config.max_width, config.max_height, s);
    if (n == static_cast<unsigned long>(-1)) throw Error("JpegEncoder: tjBufSize failed");
    if (n > capacity) capacity = n;
  }
  if (capacity > static_cast<unsigned long>(INT32_MAX)) throw Error("JpegEncoder: too large");
  handle_ = tjInitCompress();
  if (handle_ == nullptr) throw Error(std::string("JpegEncoder: ") + tjGetErrorStr2(nullptr));
  buffer_ = tjAlloc(static_cast<int>(capacity));
  if (buffer_ == nullptr) {
    tjDestroy(handle_);
    throw Error("JpegEncoder: cannot allocate the output buffer");
  }
  capacity_ = capacity;
}

JpegEncoder::~JpegEncoder() {
  tjFree(buffer_);
  if (handle_ != nullptr) tjDestroy(handle_);
}

bool JpegEncoder::setQuality(int quality) noexcept {
  if (quality < 1 || quality > 100) return false;
  config_.quality = quality;
  return true;
}

bool JpegEncoder::setSubsampling(ChromaSubsampling s) noexcept {
  if (toTj(s) < 0) return false;
  config_.subsampling = s;
  return true;
}

JpegEncodeResult JpegEncoder::encode(const RgbFrame& frame) noexcept {
  return encode(frame.data(), frame.width(), frame.height(), frame.stride());
}

// No allocation by tele (TurboJPEG's own per-image allocations aside): the output goes to the
// preallocated buffer, TJFLAG_NOREALLOC forbids TurboJPEG to replace it.
JpegEncodeResult JpegEncoder::encode(const uint8_t* rgb, int width, int height,
                                     int stride_bytes) noexcept {
  JpegEncodeResult r;
  if (rgb == nullptr || width <= 0 || height <= 0 || stride_bytes < width * kRgbBytesPerPixel) {
    r.status = JpegStatus::kInvalidArgument;
    return r;
  }
  if (width > config_.max_width || height > config_.max_height) {
    r.status = JpegStatus::kTooLarge;
    return r;
  }
  unsigned char* out = buffer_;
  unsigned long size = capacity_;
  int flags = TJFLAG_NOREALLOC;
  if (config_.fast_dct) flags |= TJFLAG_FASTDCT;
  if (tjCompress2(handle_, rgb, width, stride_bytes, height, TJPF_RGB, &out, &size,
                  toTj(config_.subsampling), config_.quality, flags) != 0 ||
      out != buffer_ || size > capacity_) {
    r.status = JpegStatus::kFailed;
    return r;
  }
  r.status = JpegStatus::kOk;
  r.bytes = std::span<const uint8_t>(buffer_, size);
  return r;
}

const char* JpegEncoder::lastError() const noexcept {
  return tjGetErrorStr2(handle_);
}

JpegDecoder::JpegDecoder() {
  handle_ = tjInitDecompress();
  if (handle_ == nullptr) throw Error(std::string("JpegDecoder: ") + tjGetErrorStr2(nullptr));
}

JpegDecoder::~JpegDecoder() {
  if (handle_ != nullptr) tjDestroy(handle_);
}

JpegStatus JpegDecoder::readHeader(std::span<const uint8_t> jpeg, JpegHeader& out) noexcept {
  if (jpeg.empty()) return JpegStatus::kInvalidArgument;
  int width = 0, height = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(handle_, jpeg.data(), static_cast<unsigned long>(jpeg.size()), &width,
                          &height, &subsamp, &colorspace) != 0) {
    resetAfterError();
    return JpegStatus::kCorrupt;
  }
  if (width <= 0 || height <= 0) return JpegStatus::kCorrupt;
  out.width = width;
  out.height = height;
  out.subsampling = fromTj(subsamp);
  return JpegStatus::kOk;
}

// No allocation by tele (TurboJPEG's own per-image allocations aside): the pixels go straight
// into the caller's frame, whose capacity is checked against the header first.
JpegStatus JpegDecoder::decode(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept {
  JpegHeader h;
  const JpegStatus hs = readHeader(jpeg, h);
  if (hs != JpegStatus::kOk) return hs;
  if (!frame.fits(h.width, h.height)) return JpegStatus::kTooLarge;
  if (!frame.setSize(h.width, h.height)) return JpegStatus::kTooLarge;
  if (tjDecompress2(handle_, jpeg.data(), static_cast<unsigned long>(jpeg.size()), frame.data(),
                    h.width, frame.stride(), h.height, TJPF_RGB, kDecodeFlags) != 0) {
    resetAfterError();
    return JpegStatus::kCorrupt;
  }
  return JpegStatus::kOk;
}

// TurboJPEG 2.1 leaves its libjpeg state mid-image after some header errors (a bogus marker
// length), and every later call on the handle fails: keep the message, start a fresh handle.
void JpegDecoder::resetAfterError() noexcept {
  std::snprintf(last_error_, sizeof(last_error_), "%s", tjGetErrorStr2(handle_));
  tjhandle fresh = tjInitDecompress();
  if (fresh == nullptr) return;  // keep the old one: better a failing decoder than none
  tjDestroy(handle_);
  handle_ = fresh;
}

const char* JpegDecoder::lastError() const noexcept {
  return last_error_;
}

}  // namespace tele::video
