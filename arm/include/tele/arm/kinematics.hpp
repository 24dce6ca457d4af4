// Kinematics of the simulated 6-axis arm: an anthropomorphic 6R arm with a spherical wrist
// (PUMA-like, no shoulder offset), forward kinematics and closed-form inverse kinematics with
// joint limits, in Eigen fixed-size types (no allocation: real-time safe).
//
// Base frame: z up, origin on the table top at the foot of joint 1. The force-torque sensor sits
// on the wrist flange; the hand's tool point is tool_length_m further along the flange z axis.
//
//   tele::ArmKinematics k(tele::ArmGeometry{});
//   tele::Pose X = k.forward(q);
//   tele::JointVector q2; bool ok = k.inverse(X, q, q2);   // nearest solution to q
#pragma once

#include <array>

#include "tele/core/types.hpp"

namespace tele {

struct ArmGeometry {
  double base_height_m = 0.35;      // joint 2 axis above the base origin
  double upper_arm_m = 0.30;        // joint 2 -> joint 3
  double forearm_m = 0.30;          // joint 3 -> wrist centre
  double wrist_to_flange_m = 0.06;  // wrist centre -> flange (sensor frame origin)
  double tool_length_m = 0.10;      // flange -> tool point (hand)
  JointVector q_min = (JointVector() << -2.9, -1.9, -2.6, -3.0, -2.0, -3.0).finished();
  JointVector q_max = (JointVector() << 2.9, 1.9, 2.6, 3.0, 2.0, 3.0).finished();
  // Home: hand 15 cm above the table, 44 cm in front of the base, pointing straight down.
  JointVector q_home =
      (JointVector() << 0.0, 0.9, 1.5, 0.0, 3.14159265358979323846 - 2.4, 0.0).finished();
};

class ArmKinematics {
 public:
  explicit ArmKinematics(const ArmGeometry& g);

  // Hand (tool point) pose in the base frame. Real-time safe.
  [[nodiscard]] Pose forward(const JointVector& q) const noexcept;
  // Sensor (flange) pose in the base frame. Real-time safe.
  [[nodiscard]] Pose sensorPose(const JointVector& q) const noexcept;
  // Points along the arm in the base frame: base, shoulder, elbow, wrist centre, flange, tool
  // point. Real-time safe.
  [[nodiscard]] std::array<Vec3, 6> jointPositions(const JointVector& q) const noexcept;
  // The IK solution within limits nearest to q_seed; false when none exists. Real-time safe.
  [[nodiscard]] bool inverse(const Pose& X_base_hand, const JointVector& q_seed,
                             JointVector& q_out) const noexcept;
  [[nodiscard]] bool withinLimits(const JointVector& q) const noexcept;
  [[nodiscard]] const ArmGeometry& geometry() const noexcept { return g_; }

 private:
  ArmGeometry g_;
};

}  // namespace tele
