// Clean shutdown on SIGINT/SIGTERM for the executables.
//
// Construct one StopSignals in main before any thread starts: it blocks the two signals in every
// thread created afterwards, so they are only ever taken synchronously by wait(), never in the
// middle of a real-time loop.
//
//   tele::StopSignals stop;
//   ... start threads ...
//   while (!stop.wait(0.5)) printStatus();   // true once SIGINT or SIGTERM arrived
#pragma once

#include <signal.h>

namespace tele {

class StopSignals {
 public:
  StopSignals();
  // Waits up to `timeout_s`; true when a stop signal has arrived (now or before).
  bool wait(double timeout_s);
  [[nodiscard]] bool stopped() const noexcept { return stopped_; }
  [[nodiscard]] int signal() const noexcept { return signal_; }

 private:
  sigset_t set_{};
  bool stopped_ = false;
  int signal_ = 0;
};

}  // namespace tele
