// Monotonic time for the whole engine.
//
// Every timestamp in tele is an int64 count of nanoseconds on CLOCK_MONOTONIC of the process that
// took it. Timestamps of the other side are translated with the clock-sync offset (net/clock_sync),
// never compared raw.
//
//   const int64_t t0 = tele::nowNs();
//   ... work ...
//   const double elapsed_ms = tele::nsToMs(tele::nowNs() - t0);
#pragma once

#include <cstdint>
#include <ctime>

namespace tele {

inline constexpr int64_t kNsPerUs = 1'000;
inline constexpr int64_t kNsPerMs = 1'000'000;
inline constexpr int64_t kNsPerS = 1'000'000'000;

// Current CLOCK_MONOTONIC time in ns. Real-time safe (vDSO, no syscall on x86-64).
inline int64_t nowNs() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

inline constexpr timespec toTimespec(int64_t t_ns) noexcept {
  return timespec{static_cast<time_t>(t_ns / kNsPerS), static_cast<long>(t_ns % kNsPerS)};
}

inline constexpr double nsToMs(int64_t ns) noexcept {
  return static_cast<double>(ns) / 1e6;
}
inline constexpr double nsToUs(int64_t ns) noexcept {
  return static_cast<double>(ns) / 1e3;
}
inline constexpr double nsToS(int64_t ns) noexcept {
  return static_cast<double>(ns) / 1e9;
}
inline constexpr int64_t msToNs(double ms) noexcept {
  return static_cast<int64_t>(ms * 1e6);
}
inline constexpr int64_t sToNs(double s) noexcept {
  return static_cast<int64_t>(s * 1e9);
}

}  // namespace tele
