#include "tele/threads/periodic_thread.hpp"

#include <time.h>

#include <cerrno>

#include "tele/core/clock.hpp"

namespace tele {

PeriodicThread::PeriodicThread(RealtimeConfig cfg, int64_t period_ns, Tick tick, bool realtime_tick)
    : cfg_(std::move(cfg)),
      period_ns_(period_ns),
      tick_(std::move(tick)),
      realtime_tick_(realtime_tick) {}

PeriodicThread::~PeriodicThread() {
  stop();
}

void PeriodicThread::start() {
  if (thread_.joinable()) return;
  running_.store(true);
  setup_state_.store(0);
  thread_ = std::thread([this] { run(); });
  // Wait for the set-up outcome; the thread notifies the atomic when done.
  for (int s = setup_state_.load(); s == 0; s = setup_state_.load()) setup_state_.wait(0);
  if (setup_state_.load() == 2) {
    thread_.join();
    running_.store(false);
    std::rethrow_exception(setup_error_);
  }
}

void PeriodicThread::stop() {
  running_.store(false, std::memory_order_relaxed);
  if (thread_.joinable()) thread_.join();
}

void PeriodicThread::run() {
  try {
    outcome_ = applyRealtime(cfg_);
    prefaultStack();
  } catch (...) {
    setup_error_ = std::current_exception();
    setup_state_.store(2);
    setup_state_.notify_all();
    return;
  }
  setup_state_.store(1);
  setup_state_.notify_all();

  int64_t deadline = monotonicNs() + period_ns_;
  uint64_t index = 0;
  while (running_.load(std::memory_order_relaxed)) {
    const timespec ts = toTimespec(deadline);
    // Only a signal interrupts an absolute sleep; any other error would not go away by retrying.
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    const int64_t wake = monotonicNs();
    wake_latency_.record(wake - deadline);

    setRealtimeSection(realtime_tick_);
    const int64_t shift = tick_(TickInfo{deadline, wake, index});
    setRealtimeSection(false);
    ticks_.store(++index, std::memory_order_relaxed);

    // Next deadline; skip (and count) the ones already past instead of running late ticks.
    deadline += period_ns_ + shift;
    const int64_t now = monotonicNs();
    if (deadline <= now) {
      const int64_t behind = (now - deadline) / period_ns_ + 1;
      deadline += behind * period_ns_;
      missed_.fetch_add(static_cast<uint64_t>(behind), std::memory_order_relaxed);
    }
  }
}

}  // namespace tele
