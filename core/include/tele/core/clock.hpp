// Time for the whole engine: one swappable clock.
//
// Every timestamp in tele is an int64 count of nanoseconds read from nowNs(): CLOCK_MONOTONIC of
// the process that took it, or, while a VirtualClock is installed (ScopedVirtualClock), that
// clock's time, which its owner moves by hand. Every timing decision of the engines (watchdog,
// clock sync, rate limits, VR sync, heartbeats and pings through net::Timer, metrics) reads
// nowNs(), so that a whole session can run in lockstep on virtual time (tools/lockstep.hpp),
// faster than real time and deterministically. Only the scheduler of tele's own periodic threads
// sleeps on the real clock (monotonicNs()); those threads do not run under a virtual clock.
// Timestamps of the other side are translated with the clock-sync offset (net/clock_sync), never
// compared raw.
//
//   const int64_t t0 = tele::nowNs();
//   ... work ...
//   const double elapsed_ms = tele::nsToMs(tele::nowNs() - t0);
//
//   tele::VirtualClock vt(1'000'000'000);
//   tele::ScopedVirtualClock use(vt);   // nowNs() reads vt from here, on every thread
//   vt.set(vt.now() + 1'000'000);       // one millisecond passes
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <ctime>
#include <stdexcept>

namespace tele {

inline constexpr int64_t kNsPerUs = 1'000;
inline constexpr int64_t kNsPerMs = 1'000'000;
inline constexpr int64_t kNsPerS = 1'000'000'000;

// Current CLOCK_MONOTONIC time in ns, whatever clock is installed. Real-time safe (vDSO, no
// syscall on x86-64).
inline int64_t monotonicNs() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

// Time that passes only when its owner says: set() from one thread, now() from any.
class VirtualClock {
 public:
  explicit VirtualClock(int64_t start_ns) noexcept : now_(start_ns) {}
  [[nodiscard]] int64_t now() const noexcept { return now_.load(std::memory_order_acquire); }
  // Moves the time to `t_ns`; never backwards (an earlier time is ignored).
  void set(int64_t t_ns) noexcept {
    if (t_ns > now_.load(std::memory_order_relaxed)) now_.store(t_ns, std::memory_order_release);
  }

 private:
  std::atomic<int64_t> now_;
};

namespace detail {
inline std::atomic<const VirtualClock*> g_virtual_clock{nullptr};
}  // namespace detail

// The engine's time in ns: the installed VirtualClock's, else monotonicNs(). Real-time safe.
inline int64_t nowNs() noexcept {
  const VirtualClock* v = detail::g_virtual_clock.load(std::memory_order_acquire);
  return v ? v->now() : monotonicNs();
}

// Whether a VirtualClock is installed. Real-time safe.
inline bool virtualTime() noexcept {
  return detail::g_virtual_clock.load(std::memory_order_acquire) != nullptr;
}

// Installs `clock` as the process's time for its lifetime (nowNs() reads it on every thread).
// One at a time: a second while one is installed throws std::logic_error. Install it before the
// engines start and remove it after they stop.
class ScopedVirtualClock {
 public:
  explicit ScopedVirtualClock(const VirtualClock& clock) {
    const VirtualClock* none = nullptr;
    if (!detail::g_virtual_clock.compare_exchange_strong(none, &clock)) {
      throw std::logic_error("a virtual clock is already installed");
    }
  }
  ~ScopedVirtualClock() { detail::g_virtual_clock.store(nullptr, std::memory_order_release); }
  ScopedVirtualClock(const ScopedVirtualClock&) = delete;
  ScopedVirtualClock& operator=(const ScopedVirtualClock&) = delete;
};

// nowNs() as a std::chrono clock, for timers that must follow the installed clock (net::Timer).
struct TeleClock {
  using rep = int64_t;                                    // NOLINT: std::chrono's names
  using period = std::nano;                               // NOLINT: std::chrono's names
  using duration = std::chrono::nanoseconds;              // NOLINT: std::chrono's names
  using time_point = std::chrono::time_point<TeleClock>;  // NOLINT: std::chrono's names
  static constexpr bool is_steady = true;                 // NOLINT: std::chrono's names
  static time_point now() noexcept { return time_point(duration(nowNs())); }
};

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
