// Simulated 6-DOF arm behind the RobotArm interface.
//
// A commanded hand pose is reached along the controller's trajectory law (motion_planner.hpp:
// quintic in time, straight line for the tool point, a quintic of the rotation vector for the
// orientation) whose duration follows the paper's motion-time model Fro(L) = a·L + b (L in mm,
// result in s) plus Gaussian noise drawn once per motion. A new target during a motion replans
// from the current position, velocity and acceleration, so streamed commands give a smooth path.
// Joint angles come from closed-form IK at every update. With speed limits (setSpeedLimits), a
// plan whose peak hand or joint speed would pass kPlanSpeedShare of a limit is stretched in time
// until it does not (the motion then takes longer than Fro(L)).
#pragma once

#include <random>

#include "tele/arm/kinematics.hpp"
#include "tele/arm/motion_planner.hpp"
#include "tele/drivers/robot_arm.hpp"

namespace tele {

struct SimArmParams {
  ArmGeometry geometry;
  double motion_a_s_per_mm = 0.022765;
  double motion_b_s = 0.457812;
  double motion_noise_s = 0.0;  // standard deviation of the per-motion duration noise
  uint64_t seed = 1;
};

class SimArm final : public RobotArm {
 public:
  explicit SimArm(const SimArmParams& params);

  CommandResult commandHandPose(const Pose& X_base_hand_target, int64_t now_ns) noexcept override;
  DeviceStatus update(int64_t now_ns) noexcept override;
  void hold(int64_t now_ns) noexcept override;
  void setSpeedLimits(double max_hand_speed_m_per_s, double max_joint_speed_rad_per_s) override;
  [[nodiscard]] const ArmState& state() const noexcept override { return state_; }
  [[nodiscard]] Pose homePose() const noexcept override;

  [[nodiscard]] const ArmKinematics& kinematics() const noexcept { return kin_; }
  // Duration (s) of the motion in progress, as planned at its latest (re)plan.
  [[nodiscard]] double plannedDurationS() const noexcept { return planner_.durationS(); }
  // Fro(L) without noise, for a distance in mm.
  [[nodiscard]] double modelDurationS(double L_mm) const noexcept;
  [[nodiscard]] uint64_t ikFailures() const noexcept { return ik_failures_; }
  // Plans stretched in time to keep within the speed limits, since construction.
  [[nodiscard]] uint64_t slowedPlans() const noexcept { return slowed_plans_; }
  // Peak hand speed (m/s) and joint speed (rad/s) of the plan in progress, as sampled along it
  // when it was made (0 at rest).
  [[nodiscard]] double plannedHandSpeed() const noexcept { return planned_hand_speed_; }
  [[nodiscard]] double plannedJointSpeed() const noexcept { return planned_joint_speed_; }

  // Plans keep their peak speeds within this share of each limit, leaving the slave's measured
  // check (which holds the arm at the limit itself) a margin for sampling between plan points.
  static constexpr double kPlanSpeedShare = 0.9;

 private:
  // Comes to rest at the arm's current state (target = current hand pose). Real-time safe.
  void restHere() noexcept;
  void setJoints(const JointVector& q) noexcept;
  // Samples the current plan from now_ns to its end: peak hand speed (m/s) and peak joint speed
  // (rad/s, finite differences of IK along the plan). Real-time safe.
  void planPeakSpeeds(int64_t now_ns, double& hand_m_per_s, double& joint_rad_per_s) const noexcept;

  SimArmParams params_;
  ArmKinematics kin_;
  ArmState state_;
  // The hand's plan; active exactly while state_.moving.
  MotionPlanner planner_;
  double noise_s_ = 0.0;
  uint64_t ik_failures_ = 0;
  double max_hand_speed_m_per_s_ = 0.0;     // 0: no limit
  double max_joint_speed_rad_per_s_ = 0.0;  // 0: no limit
  uint64_t slowed_plans_ = 0;
  double planned_hand_speed_ = 0.0;
  double planned_joint_speed_ = 0.0;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
};

}  // namespace tele
