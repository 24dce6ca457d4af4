// Who runs an engine's real-time cycle (the master's haptic tick, the slave's control tick).
//
//   kOwnThread  start() creates the periodic SCHED_FIFO thread (the default: tele-master,
//               tele-slave).
//   kHost       the integrator's loop does: a ros2_control update(), a MuJoCo step loop, a
//               vendor haptic SDK's scheduler callback calls engine.tick(nowNs()) once per period
//               on its own thread. No periodic thread of tele's is made for the cycle; the rest
//               (receive, decode, render, camera, log drain) runs as the threading mode says.
//
// With threading.mode = "single" (slave.threading.mode on the slave) a host-driven tick is the
// whole single-thread cycle on the host's thread (receive, the cycle, then decode and render, or
// the camera, when due): tele then runs no thread of its own but the log drain. With "multi"
// only the cycle moves to the host; the receive, video and render threads run as usual.
// Either way the cycle is a real-time section on the host's thread: no allocation, lock,
// blocking call, synchronous log or exception (single mode's receive and decode steps are not,
// as on tele's own thread).
#pragma once

#include <cstdint>

namespace tele {

enum class Drive : uint8_t { kOwnThread, kHost };

}  // namespace tele
