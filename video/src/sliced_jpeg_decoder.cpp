#include "tele/video/sliced_jpeg_decoder.hpp"

// jpeglib.h needs FILE and size_t declared before it.
#include <csetjmp>
#include <cstddef>
#include <cstdint>
#include <cstdio>
// clang-format off
#include <jpeglib.h>
#include <jerror.h>
// clang-format on

#include <algorithm>
#include <string>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"

namespace tele::video {
namespace {

// TJFLAG_LIMITSCANS's bound on a progressive JPEG's scans (a denial-of-service guard).
constexpr int kMaxScans = 500;
// Row pointers offered to each jpeg_read_scanlines call. libjpeg returns at most two row groups
// per call (2 x max_v_samp_factor <= 8 rows), so more would go unused; fewer would only split
// its work across more calls.
constexpr JDIMENSION kRowsPerRead = 16;
// A 2-byte buffer for jpeg_mem_src in the constructor, so that libjpeg allocates its source
// manager (once, in its permanent pool) at set-up rather than in the first begin().
constexpr unsigned char kPrimer[] = {0xFF, 0xD8};

// Where libjpeg's errors and warnings jump back to, and what they said. libjpeg's callbacks find
// it through cinfo->client_data.
struct ErrorState {
  std::jmp_buf jump{};
  char message[JMSG_LENGTH_MAX] = {};
  JpegStatus failure = JpegStatus::kCorrupt;
};

ErrorState& errorState(j_common_ptr cinfo) noexcept {
  return *static_cast<ErrorState*>(cinfo->client_data);
}

// error_exit: libjpeg cannot go on. Out of memory is a failure, anything else damaged input.
[[noreturn]] void onError(j_common_ptr cinfo) {
  ErrorState& e = errorState(cinfo);
  (*cinfo->err->format_message)(cinfo, e.message);
  e.failure = cinfo->err->msg_code == static_cast<int>(JERR_OUT_OF_MEMORY) ? JpegStatus::kFailed
                                                                           : JpegStatus::kCorrupt;
  std::longjmp(e.jump, 1);
}

// emit_message: a warning means libjpeg would paper over damaged data (grey rows, a fake end of
// image), so it ends the decode as TJFLAG_STOPONWARNING does; trace messages are ignored.
void onMessage(j_common_ptr cinfo, int msg_level) {
  if (msg_level >= 0) return;
  ErrorState& e = errorState(cinfo);
  (*cinfo->err->format_message)(cinfo, e.message);
  e.failure = JpegStatus::kCorrupt;
  std::longjmp(e.jump, 1);
}

// output_message: keep the text, never print it.
void onOutput(j_common_ptr cinfo) {
  (*cinfo->err->format_message)(cinfo, errorState(cinfo).message);
}

// progress_monitor: bound the scans as TJFLAG_LIMITSCANS does.
void onProgress(j_common_ptr cinfo) {
  if (reinterpret_cast<j_decompress_ptr>(cinfo)->input_scan_number <= kMaxScans) return;
  ErrorState& e = errorState(cinfo);
  std::snprintf(e.message, sizeof(e.message), "Progressive JPEG image has more than %d scans",
                kMaxScans);
  e.failure = JpegStatus::kCorrupt;
  std::longjmp(e.jump, 1);
}

// Runs fn() with libjpeg's errors armed to jump back here: false when libjpeg raised an error or
// a warning. longjmp skips destructors, so neither this frame nor fn's (nor anything fn calls
// before libjpeg) may hold an object that has one.
template <typename Fn>
bool guarded(ErrorState& e, Fn&& fn) noexcept {
  if (setjmp(e.jump) != 0) return false;
  fn();
  return true;
}

}  // namespace

struct SlicedJpegDecoder::Impl {
  jpeg_decompress_struct cinfo{};
  jpeg_error_mgr err{};
  jpeg_progress_mgr progress{};
  ErrorState error;
};

const char* sliceStatusName(SliceStatus s) noexcept {
  switch (s) {
    case SliceStatus::kIdle: return "idle";
    case SliceStatus::kInProgress: return "in progress";
    case SliceStatus::kDone: return "done";
    case SliceStatus::kError: return "error";
  }
  return "unknown";
}

SlicedJpegDecoder::SlicedJpegDecoder() : impl_(std::make_unique<Impl>()) {
  Impl& d = *impl_;
  // Our error manager before jpeg_create_decompress, which reports through it (and keeps
  // cinfo.err and cinfo.client_data when it clears the rest).
  d.cinfo.err = jpeg_std_error(&d.err);
  d.err.error_exit = onError;
  d.err.emit_message = onMessage;
  d.err.output_message = onOutput;
  d.cinfo.client_data = &d.error;
  const bool created = guarded(d.error, [&d] {
    jpeg_create_decompress(&d.cinfo);
    jpeg_mem_src(&d.cinfo, kPrimer, sizeof(kPrimer));
  });
  if (!created) {
    jpeg_destroy_decompress(&d.cinfo);
    throw Error(std::string("SlicedJpegDecoder: libjpeg: ") + d.error.message);
  }
  d.progress.progress_monitor = onProgress;
  d.cinfo.progress = &d.progress;
}

SlicedJpegDecoder::~SlicedJpegDecoder() {
  jpeg_destroy_decompress(&impl_->cinfo);
}

SliceStatus SlicedJpegDecoder::fail(JpegStatus s, const char* message) noexcept {
  // Back to libjpeg's start state whatever it was in, freeing the image's memory.
  jpeg_abort_decompress(&impl_->cinfo);
  phase_ = Phase::kIdle;
  frame_ = nullptr;
  status_ = s;
  last_error_ = message;
  return SliceStatus::kError;
}

void SlicedJpegDecoder::abort() noexcept {
  if (phase_ == Phase::kIdle) return;
  jpeg_abort_decompress(&impl_->cinfo);
  phase_ = Phase::kIdle;
  frame_ = nullptr;
}

JpegStatus SlicedJpegDecoder::begin(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept {
  abort();
  rows_done_ = 0;
  // jpeg_mem_src refuses an empty buffer with an error; say why instead.
  if (jpeg.empty()) {
    fail(JpegStatus::kInvalidArgument, "empty input");
    return status_;
  }
  jpeg_decompress_struct& cinfo = impl_->cinfo;
  // The memory source reads only inside the span; past its end it warns (and so fails here).
  int header = JPEG_SUSPENDED;
  if (!guarded(impl_->error, [&] {
        jpeg_mem_src(&cinfo, jpeg.data(), static_cast<unsigned long>(jpeg.size()));
        header = jpeg_read_header(&cinfo, TRUE);
      })) {
    fail(impl_->error.failure, impl_->error.message);
    return status_;
  }
  if (header != JPEG_HEADER_OK) {
    fail(JpegStatus::kCorrupt, "no image in the JPEG stream");
    return status_;
  }
  // tjDecompress2's settings for TJPF_RGB with flags 0 (libjpeg's defaults, spelled out), so the
  // pixels match JpegDecoder's exactly.
  cinfo.out_color_space = JCS_RGB;
  cinfo.dct_method = JDCT_ISLOW;
  cinfo.do_fancy_upsampling = TRUE;
  cinfo.scale_num = 1;
  cinfo.scale_denom = 1;
  // libjpeg bounds the header's size to 65500 (so the casts hold); the frame's capacity decides.
  const int width = static_cast<int>(cinfo.image_width);
  const int height = static_cast<int>(cinfo.image_height);
  if (!frame.fits(width, height) || !frame.setSize(width, height)) {
    fail(JpegStatus::kTooLarge, "image larger than the frame's capacity");
    return status_;
  }
  frame_ = &frame;
  phase_ = Phase::kHeaderRead;
  status_ = JpegStatus::kOk;
  return status_;
}

SliceStatus SlicedJpegDecoder::step(int64_t deadline_ns) noexcept {
  if (phase_ == Phase::kIdle) return SliceStatus::kIdle;
  jpeg_decompress_struct& cinfo = impl_->cinfo;
  RgbFrame& frame = *frame_;
  // The first slice sets the decompression up (libjpeg's per-image allocations happen here).
  if (phase_ == Phase::kHeaderRead) {
    if (!guarded(impl_->error, [&cinfo] { (void)jpeg_start_decompress(&cinfo); })) {
      return fail(impl_->error.failure, impl_->error.message);
    }
    phase_ = Phase::kScanning;
  }
  // Each row of the output must land inside the frame, also if the caller resized it meanwhile.
  if (cinfo.output_width != static_cast<JDIMENSION>(frame.width()) ||
      cinfo.output_height != static_cast<JDIMENSION>(frame.height()) ||
      cinfo.output_components != kRgbBytesPerPixel) {
    return fail(JpegStatus::kInvalidArgument, "frame resized during the decode");
  }
  // jpeg_read_scanlines calls (1-4 rows each) until the deadline, at least one; an untimed step
  // reads no clock.
  const bool timed = deadline_ns != INT64_MAX;
  const bool read = guarded(impl_->error, [&] {
    do {
      JSAMPROW rows[kRowsPerRead];
      const JDIMENSION y = cinfo.output_scanline;
      const JDIMENSION n = std::min(kRowsPerRead, cinfo.output_height - y);
      for (JDIMENSION i = 0; i < n; ++i) rows[i] = frame.row(static_cast<int>(y + i));
      (void)jpeg_read_scanlines(&cinfo, rows, n);
    } while (cinfo.output_scanline < cinfo.output_height && (!timed || nowNs() < deadline_ns));
  });
  rows_done_ = static_cast<int>(cinfo.output_scanline);
  if (!read) return fail(impl_->error.failure, impl_->error.message);
  if (cinfo.output_scanline < cinfo.output_height) {
    ++slices_;
    return SliceStatus::kInProgress;
  }
  // Read on to the end-of-image marker, so a damaged tail is refused too; frees the image's
  // memory.
  if (!guarded(impl_->error, [&cinfo] { (void)jpeg_finish_decompress(&cinfo); })) {
    return fail(impl_->error.failure, impl_->error.message);
  }
  phase_ = Phase::kIdle;
  frame_ = nullptr;
  status_ = JpegStatus::kOk;
  return SliceStatus::kDone;
}

JpegStatus SlicedJpegDecoder::decode(std::span<const uint8_t> jpeg, RgbFrame& frame) noexcept {
  if (begin(jpeg, frame) != JpegStatus::kOk) return status_;
  (void)step(INT64_MAX);
  return status_;
}

}  // namespace tele::video
