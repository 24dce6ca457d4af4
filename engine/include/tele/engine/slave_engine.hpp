// The slave side as a library: commands in to the robot arm, force-torque samples out to the
// master the moment they are sensed.
//
// Threads (created by start(), joined by stop()):
//   control  periodic at slave.control_rate_hz (SCHED_FIFO): takes the newest command from the
//            receive ring and hands it to the arm, steps the arm, samples the FTS at its rate and
//            sends each sample at once; real-time safe after start.
//   net-rx   Asio on the control socket: decodes and validates every datagram, pushes commands
//            (in order only) into the SPSC ring, answers clock pings at once, learns the
//            master's address, sends heartbeats carrying the hand pose.
//
//   tele::SlaveEngine slave(profile, my_arm, my_fts);
//   slave.start(); ... slave.stop();
//   nlohmann::json m = slave.metrics();
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tele/config/profile.hpp"
#include "tele/drivers/force_torque_sensor.hpp"
#include "tele/drivers/robot_arm.hpp"

namespace tele {

struct SlaveStatus {
  std::string link_state;
  uint64_t commands_received = 0;
  uint64_t ft_samples_sent = 0;
  double force_N = 0.0;  // magnitude of the newest sensed force (tared)
  bool moving = false;
  uint64_t rejected = 0;  // datagrams refused, all reasons
};

class SlaveEngine {
 public:
  // `arm` and `fts` must outlive the engine.
  SlaveEngine(const Profile& profile, RobotArm& arm, ForceTorqueSensor& fts);
  ~SlaveEngine();
  SlaveEngine(const SlaveEngine&) = delete;
  SlaveEngine& operator=(const SlaveEngine&) = delete;

  // Opens the devices, binds the socket, starts the threads. Throws tele::Error. An engine runs
  // once: start() after stop() throws.
  void start();
  // Holds the arm, stops and joins the threads, closes the devices. Idempotent.
  void stop();

  [[nodiscard]] SlaveStatus status() const;
  // Every metric as JSON. Call after stop() (before it, the loops are still writing); while
  // running, use status().
  [[nodiscard]] nlohmann::json metrics() const;
  [[nodiscard]] uint16_t controlPort() const;

 public:
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace tele
