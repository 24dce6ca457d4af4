// The slave side as a library: commands in to the robot arm, force-torque samples out to the
// master the moment they are sensed.
//
// Threads (created by start(), joined by stop()):
//   control  periodic at slave.control_rate_hz (SCHED_FIFO): steps the arm, checks the safety
//            limits (the watchdog, the e-stop, measured speeds, the workspace, the contact
//            force: docs/safety.md), takes the newest command from the receive ring and hands it
//            to the arm unless a limit refuses it, samples the FTS at its rate and sends each
//            sample at once; reports each motion's start and end (and, for a command that asks,
//            an outcome without motion) and the arm's state at sync.arm_state_hz; real-time safe
//            after start.
//   net-rx   Asio on the control and video sockets: decodes and validates every datagram,
//            pushes commands (in order only) into the SPSC ring, answers clock pings at once,
//            learns the master's addresses, queues camera controls, latches and clears the
//            e-stop (answering at once), sends heartbeats carrying the hand pose, the camera
//            state and the safety state.
//   camera   periodic at video.fps (SCHED_OTHER by default): applies camera controls,
//            captures, encodes (TurboJPEG) and sends the frame as fragments on the video socket.
//   rt-log   drains the control thread's lock-free log ring (safety events).
// slave.threading.mode = "single" runs all three in the control thread's tick, in that order
// (receive, control, camera when a frame is due): the paper's single-thread method.
//
//   tele::SlaveEngine slave(profile, my_arm, my_fts);
//   slave.start(); ... slave.stop();
//   nlohmann::json m = slave.metrics();
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tele/config/profile.hpp"
#include "tele/drivers/camera.hpp"
#include "tele/drivers/force_torque_sensor.hpp"
#include "tele/drivers/robot_arm.hpp"
#include "tele/engine/drive.hpp"
#include "tele/net/datagram_channel.hpp"

namespace tele {

struct SlaveStatus {
  LinkState link_state = LinkState::kConnecting;  // of the master's datagrams
  uint64_t commands_received = 0;
  uint64_t ft_samples_sent = 0;
  double force_N = 0.0;  // magnitude of the newest sensed force (tared)
  bool moving = false;
  uint64_t rejected = 0;           // datagrams refused, all reasons
  uint64_t auth_rejected = 0;      // datagrams that did not authenticate (both channels)
  uint64_t replay_rejected = 0;    // authentic datagrams seen before or out of the window
  Pose X_base_hand;                // the hand's pose at the newest control tick
  uint64_t watchdog_stops = 0;     // link losses the watchdog held the arm for
  uint64_t watchdog_resumes = 0;   // link returns after those
  bool estop_engaged = false;      // the latched e-stop
  uint64_t safety_stops = 0;       // the arm held for safety, every reason
  std::string last_stop = "none";  // why it was last held (net::safetyStopName)
  uint64_t device_faults = 0;      // arm updates and sensor samples that reported a fault
};

class SlaveEngine {
 public:
  // `arm`, `fts` and `camera` must outlive the engine. Without a camera (or with
  // video.enabled false) no video is sent. Throws tele::ConfigError on inconsistent settings.
  SlaveEngine(const Profile& profile, RobotArm& arm, ForceTorqueSensor& fts,
              Camera* camera = nullptr);
  ~SlaveEngine();
  SlaveEngine(const SlaveEngine&) = delete;
  SlaveEngine& operator=(const SlaveEngine&) = delete;

  // Opens the devices, binds the socket, starts the threads; with Drive::kHost no control thread
  // (drive.hpp): the caller's loop calls tick(). Throws tele::Error. An engine runs once: start()
  // after stop() throws.
  void start(Drive drive = Drive::kOwnThread);
  // Host-driven (start(Drive::kHost)): one control cycle now, on the caller's thread, at
  // slave.control_rate_hz; `now_ns` is nowNs(). One thread calls it, between start() and
  // stop(). Real-time safe in multi mode; in single mode as the single-thread tick (drive.hpp).
  void tick(int64_t now_ns) noexcept;
  // Holds the arm, stops and joins the threads, closes the devices. Idempotent.
  void stop();
  // Before start(): the control channel comes from `transport` (which must outlive the engine)
  // instead of a UDP socket, e.g. a net::SimNetwork for a lockstep session on virtual time
  // (tools/lockstep.hpp). The video channel stays on UDP. Throws tele::Error after start().
  void setTransport(net::Transport& transport);

  [[nodiscard]] SlaveStatus status() const;
  // Every metric as JSON, from any thread, while the engine runs too (every figure is read from
  // an atomic, a histogram or a mailbox its thread publishes); final after stop(). Allocates.
  [[nodiscard]] nlohmann::json metrics() const;
  [[nodiscard]] uint16_t controlPort() const;
  // The local port of the video socket (after start(); 0 without a camera).
  [[nodiscard]] uint16_t videoPort() const;

 public:
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace tele
