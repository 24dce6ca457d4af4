// A periodic real-time thread: runs a tick function at a fixed period against absolute deadlines
// (clock_nanosleep on CLOCK_MONOTONIC, TIMER_ABSTIME), so errors never accumulate.
//
// The thread applies its RealtimeConfig first; start() returns once it has, and rethrows a
// set-up failure (enforced real-time request) in the caller. Wake latency (actual wake minus
// deadline) goes into a histogram. A missed deadline is skipped, not caught up, and counted.
// The tick may return a phase shift (ns) to move the next deadlines, for loops that align
// themselves to an incoming stream.
//
//   tele::PeriodicThread loop(rt_cfg, 1'000'000, [&](const tele::TickInfo& t) noexcept {
//     ... real-time work ...
//     return int64_t{0};
//   });
//   loop.start(); ... loop.stop();
#pragma once

#include <atomic>
#include <cstdint>
#include <exception>
#include <functional>
#include <thread>

#include "tele/core/histogram.hpp"
#include "tele/threads/realtime.hpp"

namespace tele {

struct TickInfo {
  int64_t deadline_ns;  // when this tick was due
  int64_t wake_ns;      // when the thread woke for it
  uint64_t index;       // 0, 1, 2, ...
};

class PeriodicThread {
 public:
  // Return value: phase shift in ns added to all later deadlines (0 to keep the phase).
  using Tick = std::function<int64_t(const TickInfo&)>;

  // realtime_tick: the tick runs inside a real-time section (inRealtimeSection(), which the
  // tests' guard checks); false for periodic work that may allocate, such as a camera.
  PeriodicThread(RealtimeConfig cfg, int64_t period_ns, Tick tick, bool realtime_tick = true);
  ~PeriodicThread();
  PeriodicThread(const PeriodicThread&) = delete;
  PeriodicThread& operator=(const PeriodicThread&) = delete;

  // Spawns the thread and waits until its real-time set-up is done. Throws what set-up threw.
  void start();
  // Asks the loop to finish after its current tick and joins it. Idempotent.
  void stop();

  [[nodiscard]] const Histogram& wakeLatencyNs() const noexcept { return wake_latency_; }
  [[nodiscard]] uint64_t ticks() const noexcept { return ticks_.load(std::memory_order_relaxed); }
  [[nodiscard]] uint64_t missedDeadlines() const noexcept {
    return missed_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] const RealtimeOutcome& outcome() const noexcept { return outcome_; }
  [[nodiscard]] int64_t periodNs() const noexcept { return period_ns_; }

 private:
  void run();

  RealtimeConfig cfg_;
  int64_t period_ns_;
  Tick tick_;
  bool realtime_tick_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<int> setup_state_{0};  // 0 pending, 1 done, 2 failed
  std::exception_ptr setup_error_;
  RealtimeOutcome outcome_;
  Histogram wake_latency_;
  std::atomic<uint64_t> ticks_{0};
  std::atomic<uint64_t> missed_{0};
};

}  // namespace tele
