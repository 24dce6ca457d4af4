// Simulated 6-DOF arm behind the RobotArm interface.
//
// A commanded hand pose is reached along the controller's trajectory law (motion_planner.hpp:
// quintic in time, straight line for the tool point, a quintic of the rotation vector for the
// orientation) whose duration follows the paper's motion-time model Fro(L) = a·L + b (L in mm,
// result in s) plus Gaussian noise drawn once per motion. A new target during a motion replans
// from the current position, velocity and acceleration, so streamed commands give a smooth path.
// Joint angles come from closed-form IK at every update.
#pragma once

#include <random>

#include "tele/drivers/kinematics.hpp"
#include "tele/drivers/motion_planner.hpp"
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
  void update(int64_t now_ns) noexcept override;
  void hold(int64_t now_ns) noexcept override;
  [[nodiscard]] const ArmState& state() const noexcept override { return state_; }
  [[nodiscard]] Pose homePose() const noexcept override;

  [[nodiscard]] const ArmKinematics& kinematics() const noexcept { return kin_; }
  // Duration (s) of the motion in progress, as planned at its latest (re)plan.
  [[nodiscard]] double plannedDurationS() const noexcept { return planner_.durationS(); }
  // Fro(L) without noise, for a distance in mm.
  [[nodiscard]] double modelDurationS(double L_mm) const noexcept;
  [[nodiscard]] uint64_t ikFailures() const noexcept { return ik_failures_; }

 private:
  // Comes to rest at the arm's current state (target = current hand pose). Real-time safe.
  void restHere() noexcept;
  void setJoints(const JointVector& q) noexcept;

  SimArmParams params_;
  ArmKinematics kin_;
  ArmState state_;
  // The hand's plan; active exactly while state_.moving.
  MotionPlanner planner_;
  double noise_s_ = 0.0;
  uint64_t ik_failures_ = 0;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
};

}  // namespace tele
