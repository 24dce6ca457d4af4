// Waiting for a condition in a test, with a deadline instead of a sleep-and-hope.
//
//   REQUIRE(tele::test::waitFor([&] { return engine.status().ft_samples > 100; }));
//
// The deadline only bounds a hung test. The sanitizer builds run the suite on a busy 2-core
// machine, several times slower than an idle one: a shorter deadline than the default must
// still be tens of seconds, never how long the condition takes on an idle machine.
#pragma once

#include <chrono>
#include <thread>

#include "tele/core/clock.hpp"

namespace tele::test {

// Polls `done` every millisecond until it holds (true) or `timeout_s` has passed (its last value).
// The default deadline is long: it only bounds a hung test on a loaded machine.
template <typename Pred>
bool waitFor(Pred done, double timeout_s = 120.0) {
  const int64_t deadline = nowNs() + sToNs(timeout_s);
  while (!done()) {
    if (nowNs() > deadline) return done();
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

}  // namespace tele::test
