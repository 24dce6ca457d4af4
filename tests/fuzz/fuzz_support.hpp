// Helpers shared by the fuzz targets in tests/fuzz/ (docs/fuzzing.md).
//
// TELE_FUZZ_CHECK states an invariant a target checks beyond the sanitizers; a violation prints
// the condition and aborts, which libFuzzer and the replay runner (replay_main.cpp) both report
// as a crash. ByteReader takes little-endian fields from the front of a fuzz input; past the end
// it reads zeros, so every input, however short, is a valid one.
//
//   tele::fuzz::ByteReader in({data, size});
//   const size_t slots = 1 + in.take<uint8_t>() % 8;
//   TELE_FUZZ_CHECK(reasm.pendingFrames() <= slots);
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <type_traits>

#define TELE_FUZZ_CHECK(cond) \
  ((cond) ? static_cast<void>(0) : ::tele::fuzz::checkFailed(#cond, __FILE__, __LINE__))

namespace tele::fuzz {

// Reports a failed TELE_FUZZ_CHECK and aborts.
[[noreturn]] inline void checkFailed(const char* what, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: fuzz invariant failed: %s\n", file, line, what);
  std::abort();
}

// Reads fields from the front of a fuzz input.
class ByteReader {
 public:
  explicit ByteReader(std::span<const uint8_t> in) : in_(in) {}

  [[nodiscard]] size_t remaining() const { return in_.size() - pos_; }
  [[nodiscard]] bool empty() const { return remaining() == 0; }

  // An unsigned integer of sizeof(T) bytes, little-endian; bytes past the end read as 0.
  template <typename T>
  T take() {
    static_assert(std::is_unsigned_v<T>);
    T v = 0;
    for (size_t i = 0; i < sizeof(T); ++i) {
      const uint8_t b = pos_ < in_.size() ? in_[pos_++] : uint8_t{0};
      v = static_cast<T>(v | static_cast<T>(T{b} << (8 * i)));
    }
    return v;
  }

  // The next n bytes, or fewer at the end of the input.
  std::span<const uint8_t> takeBytes(size_t n) {
    n = std::min(n, remaining());
    const auto s = in_.subspan(pos_, n);
    pos_ += n;
    return s;
  }

 private:
  std::span<const uint8_t> in_;
  size_t pos_ = 0;
};

}  // namespace tele::fuzz
