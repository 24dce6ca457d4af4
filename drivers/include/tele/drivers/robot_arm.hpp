// Robot arm interface: a 6-DOF arm commanded by hand pose in its base frame.
//
// The slave engine calls commandHandPose() when a new target arrives and update() once per
// control tick; both are real-time safe. A hardware driver forwards targets to its controller;
// the simulation (sim_arm.hpp) integrates the motion itself.
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"
#include "tele/drivers/device_status.hpp"

namespace tele {

struct ArmState {
  JointVector q = JointVector::Zero();  // joint angles (rad)
  Pose X_base_hand;                     // tool point (hand) in the base frame
  Pose X_base_sensor;                   // force-torque sensor frame in the base frame
  Vec3 v_hand_base = Vec3::Zero();      // tool point velocity (m/s)
  bool moving = false;                  // a commanded motion is in progress
  uint64_t motion_id = 0;               // increments at the start of each motion from rest
};

enum class CommandResult : uint8_t {
  kAccepted,
  kUnchanged,    // equal to the current target within tolerance; nothing to do
  kUnreachable,  // no inverse-kinematics solution within joint limits
  kInvalid,      // non-finite or non-unit orientation
};

class RobotArm {
 public:
  virtual ~RobotArm() = default;

  virtual void open() {}
  virtual void close() {}
  // Sets a new hand target (base frame). Real-time safe; never moves the arm on kUnreachable or
  // kInvalid.
  virtual CommandResult commandHandPose(const Pose& X_base_hand_target,
                                        int64_t now_ns) noexcept = 0;
  // Advances the arm to `now_ns` (reads its joints). Not ok: state() is not the arm's now.
  // Real-time safe.
  virtual DeviceStatus update(int64_t now_ns) noexcept = 0;
  // Stops where the arm is (zero velocity). Real-time safe.
  virtual void hold(int64_t now_ns) noexcept = 0;
  // Speed limits for the motions commandHandPose() plans from now on: the hand's tool point no
  // faster than `max_hand_speed_m_per_s`, no joint faster than `max_joint_speed_rad_per_s` (0:
  // no limit). A driver whose controller cannot limit speed may ignore it: the slave engine
  // also holds the arm when it measures either speed above its limit. Before start; not
  // real-time.
  virtual void setSpeedLimits(double /*max_hand_speed_m_per_s*/,
                              double /*max_joint_speed_rad_per_s*/) {}
  [[nodiscard]] virtual const ArmState& state() const noexcept = 0;
  // The hand pose the arm starts in; the master anchors its mapping to it.
  [[nodiscard]] virtual Pose homePose() const noexcept = 0;
};

}  // namespace tele
