#include "tele/threads/signals.hpp"

#include <pthread.h>

#include <cerrno>
#include <cmath>
#include <ctime>

namespace tele {

StopSignals::StopSignals() {
  sigemptyset(&set_);
  sigaddset(&set_, SIGINT);
  sigaddset(&set_, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set_, nullptr);
}

bool StopSignals::wait(double timeout_s) {
  if (stopped_) return true;
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(timeout_s);
  ts.tv_nsec = static_cast<long>((timeout_s - std::floor(timeout_s)) * 1e9);
  const int s = sigtimedwait(&set_, nullptr, &ts);
  if (s > 0) {
    stopped_ = true;
    signal_ = s;
  }
  return stopped_;
}

}  // namespace tele
