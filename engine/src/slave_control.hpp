// The slave's control loop, one tick per control period: the arm stepped to now (a motion that
// ends is reported), the safety supervisor's rules applied (a stop holds the arm), the newest
// command from the ring checked and handed to the arm (a motion that starts is reported), the arm
// state sent at sync.arm_state_hz and the force-torque sensor sampled, tared and sent to the
// master the moment it is sensed.
//
//   SlaveControl control(profile, arm, fts, clock, safety, link, cmd_ring, hand, applied, rtlog);
//   control.tick(t);   // control thread (or the host's), every period
//
// Threads: tick() on the control thread only (real-time safe: no allocation, lock, blocking call
// or synchronous log). What it publishes (the hand, the newest applied command, the counts) goes
// through mailboxes and atomics that any thread reads.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>

#include "device_fault_watch.hpp"
#include "passivity.hpp"
#include "side_common.hpp"
#include "slave_link.hpp"
#include "surface_estimator.hpp"
#include "tele/drivers/force_torque_sensor.hpp"
#include "tele/drivers/robot_arm.hpp"
#include "tele/engine/safety_supervisor.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/rt_log.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele::detail {

class SlaveControl {
 public:
  // Throws ConfigError when the sensor's rate is not positive or above the control rate.
  SlaveControl(const Profile& p, RobotArm& arm, ForceTorqueSensor& fts, const SideClock& clock,
               SafetySupervisor& safety, SlaveLink& link, SpscRing<CommandArrival>& commands,
               Mailbox<Pose>& hand, std::atomic<uint32_t>& applied_seq,
               const Mailbox<net::EnergyMsg>& master_energy, RtLog& log);

  // One control tick. Real-time safe.
  void tick(const TickInfo& t) noexcept;

  // Any thread.
  [[nodiscard]] double forceN() const noexcept;  // the newest sample's force, sensor frame
  [[nodiscard]] bool moving() const noexcept { return moving_.load(); }
  [[nodiscard]] uint64_t ftSamplesSent() const noexcept { return ft_samples_sent_.load(); }
  [[nodiscard]] uint64_t deviceFaults() const noexcept {
    return arm_faults_.faults() + fts_faults_.faults();
  }
  // The command, FT, tare, arm and device counts: the metrics builder places them.
  [[nodiscard]] nlohmann::json json() const;
  // The passivity controller's figures (tdpa), null otherwise.
  [[nodiscard]] nlohmann::json passivityJson() const;
  // The surface estimator's figures (local_model), null otherwise.
  [[nodiscard]] nlohmann::json estimatorJson() const;

 private:
  // The motion in progress, as reported to the master (MotionReportMsg).
  struct MotionTrack {
    bool moving = false;
    uint32_t motion_id = 0;
    uint32_t replans = 0;
    int64_t start_ns = 0;
    int64_t segment_ns = 0;
    Pose X_start;
    Vec3 p_segment = Vec3::Zero();
    Pose target;
    double L_mm = 0.0;
    CommandArrival cmd;  // the command of the latest (re)plan
  };
  struct Tare {
    int samples = 0;
    Wrench bias;
  };

  void safetyHold(int64_t now) noexcept;
  void applyCommand(const CommandArrival& c, int64_t now) noexcept;
  void refuseCommand(const CommandArrival& c, int64_t now, bool wants_report) noexcept;
  void sendMotionReport(net::MotionEvent event, int64_t now) noexcept;
  void sendOutcome(net::MotionEvent event, const CommandArrival& c, int64_t now) noexcept;
  void sendArmState(const ArmState& st, int64_t now) noexcept;
  void sendToMaster(const net::Payload& payload, std::atomic<uint64_t>& sent) noexcept;
  void sampleAndSend(const ArmState& st) noexcept;
  // control.architecture = "tdpa": the newest master energies and this tick's observation.
  void observePort(const ArmState& st) noexcept;
  // The pose the servo is given for `cmd`: held back along the contact normal by the PC (tdpa).
  [[nodiscard]] Pose servoSetpoint(const Pose& cmd, const ArmState& st) noexcept;

  const Profile& p_;
  RobotArm& arm_;
  ForceTorqueSensor& fts_;
  const SideClock& clock_;
  SafetySupervisor& safety_;
  SlaveLink& link_;
  SpscRing<CommandArrival>& commands_;
  Mailbox<Pose>& hand_;
  std::atomic<uint32_t>& applied_seq_;
  const Mailbox<net::EnergyMsg>& master_energy_;
  std::unique_ptr<SlavePassivity> pc_;           // tdpa and local_model (its fallback)
  std::unique_ptr<SurfaceEstimator> estimator_;  // local_model only
  bool master_direct_ = false;  // local_model: the master renders the measured force (fallback)
  uint32_t model_seq_ = 0;
  const uint64_t fts_divider_;
  const uint64_t arm_state_divider_;
  DeviceFaultWatch arm_faults_;
  DeviceFaultWatch fts_faults_;

  // The control thread's.
  CommandArrival newest_cmd_;
  MotionTrack track_;
  bool have_refused_ = false;
  Pose last_refused_;         // the newest refused target
  uint32_t control_seq_ = 0;  // sequence of the reports and arm states
  uint32_t ft_seq_ = 0;
  uint64_t ft_index_ = 0;
  Wrench tare_sum_;
  Tare tare_;
  Vec3 f_env_base_ = Vec3::Zero();  // the newest sample's force on the tool (base frame, tared)
  bool pc_cmd_valid_ = false;       // tdpa: pc_cmd_ was obeyed and no safety hold since
  Pose pc_cmd_;                     // tdpa: the newest command the servo tracks
  uint32_t energy_seq_ = 0;
  uint64_t energy_version_ = 0;  // of master_energy_, the newest taken

  // Written by the control thread, read by any.
  Mailbox<Tare> tare_out_;
  std::atomic<uint64_t> motions_{0};
  std::atomic<bool> moving_{false};
  std::atomic<uint64_t> commands_applied_{0};
  std::atomic<uint64_t> commands_unchanged_{0};
  std::atomic<uint64_t> commands_unreachable_{0};
  std::atomic<uint64_t> commands_invalid_{0};
  std::atomic<uint64_t> commands_superseded_{0};
  std::atomic<uint64_t> commands_while_moving_{0};  // blocking mode keeps this at zero
  std::atomic<uint64_t> motion_reports_sent_{0};
  std::atomic<uint64_t> arm_states_sent_{0};
  std::atomic<uint64_t> safety_states_sent_{0};
  std::atomic<uint64_t> ft_samples_sent_{0};
  std::atomic<uint64_t> ft_unsent_no_peer_{0};
  std::array<std::atomic<double>, 3> last_force_N_{};
};

}  // namespace tele::detail
