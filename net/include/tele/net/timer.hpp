// An Asio timer on the engine's clock (tele::TeleClock, that is nowNs()). On real time it is a
// steady timer. Under a VirtualClock it expires when virtual time reaches its deadline: its
// io_context then checks it at every poll (the reactor is told to wait for nothing), so that
// heartbeats and pings follow a lockstep session's time. Under a virtual clock poll() the
// io_context; run() would spin.
//
//   tele::net::Timer t(io);
//   t.expires_after(std::chrono::milliseconds(20));
//   t.async_wait([](asio::error_code ec) { if (!ec) ... });
#pragma once

#include <asio/basic_waitable_timer.hpp>

#include "tele/core/clock.hpp"

namespace tele::net {

// How long the reactor waits for a timer: the time left on real time, nothing on virtual time
// (which moves only between polls). The names are Asio's.
struct TeleWaitTraits {
  static TeleClock::duration to_wait_duration(const TeleClock::duration& d) noexcept {  // NOLINT
    return virtualTime() ? TeleClock::duration::zero() : d;
  }
  static TeleClock::duration to_wait_duration(const TeleClock::time_point& t) noexcept {  // NOLINT
    return virtualTime() ? TeleClock::duration::zero() : t - TeleClock::now();
  }
};

using Timer = asio::basic_waitable_timer<TeleClock, TeleWaitTraits>;

}  // namespace tele::net
