// Shared plumbing of the tele executables: the wait-for-stop loop and summary formatting.
#pragma once

#include <cmath>
#include <functional>
#include <string>

#include "tele/core/clock.hpp"
#include "tele/threads/signals.hpp"

namespace tele::app {

// Blocks until SIGINT/SIGTERM or until `duration_s` (0: no limit) has passed, calling `tick`
// every `period_s`.
inline void runUntilStopped(StopSignals& stop, double duration_s, double period_s,
                            const std::function<void(double elapsed_s)>& tick) {
  const int64_t t0 = nowNs();
  for (;;) {
    const double elapsed = nsToS(nowNs() - t0);
    const double left = duration_s > 0 ? duration_s - elapsed : period_s;
    if (left <= 0) return;
    if (stop.wait(std::min(period_s, left))) return;
    if (tick) tick(nsToS(nowNs() - t0));
  }
}

inline std::string fixed(double v, int decimals = 2) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

}  // namespace tele::app
