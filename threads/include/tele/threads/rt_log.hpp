// Lock-free logging for real-time threads.
//
// A real-time thread never formats or writes a log line itself: it pushes a fixed-size record
// (a format string literal and up to four numbers) into its own SPSC ring, and a background
// drain thread formats the records through spdlog. A full ring drops the record and counts it.
//
//   tele::RtLog log(256);                                  // configure time, one per RT thread
//   tele::RtLogDrain drain; drain.add(log); drain.start();
//   log.warn("FT sample {} arrived {} ms late", seq, ms);  // real-time safe
#pragma once

#include <spdlog/common.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include "tele/threads/spsc_ring.hpp"

namespace tele {

struct RtLogRecord {
  const char* fmt = "";  // must be a string literal (static storage)
  std::array<double, 4> args{};
  uint8_t nargs = 0;
  spdlog::level::level_enum level = spdlog::level::info;
};

class RtLog {
 public:
  explicit RtLog(size_t capacity = 256) : ring_(capacity) {}

  // Real-time safe: no allocation, no lock, no formatting.
  template <typename... A>
  void log(spdlog::level::level_enum level, const char* fmt, A... a) noexcept {
    static_assert(sizeof...(A) <= 4, "at most four arguments");
    RtLogRecord r;
    r.fmt = fmt;
    r.level = level;
    r.nargs = sizeof...(A);
    size_t i = 0;
    ((r.args[i++] = static_cast<double>(a)), ...);
    if (!ring_.tryPush(r)) dropped_.fetch_add(1, std::memory_order_relaxed);
  }
  template <typename... A>
  void info(const char* fmt, A... a) noexcept {
    log(spdlog::level::info, fmt, a...);
  }
  template <typename... A>
  void warn(const char* fmt, A... a) noexcept {
    log(spdlog::level::warn, fmt, a...);
  }

  [[nodiscard]] uint64_t dropped() const noexcept {
    return dropped_.load(std::memory_order_relaxed);
  }

 private:
  friend class RtLogDrain;
  SpscRing<RtLogRecord> ring_;
  std::atomic<uint64_t> dropped_{0};
};

// Formats and writes the records of a set of RtLogs from one background thread.
class RtLogDrain {
 public:
  RtLogDrain() = default;
  ~RtLogDrain();
  RtLogDrain(const RtLogDrain&) = delete;
  RtLogDrain& operator=(const RtLogDrain&) = delete;

  void add(RtLog& log) { logs_.push_back(&log); }  // before start()
  void start();
  void stop();  // joins, then drains what is left
  // Writes every pending record now. The one consumer of the rings: call it only while the drain
  // thread is not running (stop() does, for what is left).
  void drainOnce();

 private:
  std::vector<RtLog*> logs_;
  std::thread thread_;
  std::atomic<bool> running_{false};
};

}  // namespace tele
