// Simulated 6-DOF arm behind the RobotArm interface.
//
// A commanded hand pose is reached along a smooth profile (quintic in time, straight line for the
// tool point, slerp for the orientation) whose duration follows the paper's motion-time model
// Fro(L) = a·L + b (L in mm, result in s) plus Gaussian noise drawn once per motion. A new target
// during a motion replans from the current position, velocity and acceleration, so streamed
// commands give a smooth path. Joint angles come from closed-form IK at every update.
#pragma once

#include <array>
#include <random>

#include "tele/drivers/kinematics.hpp"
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
  [[nodiscard]] double plannedDurationS() const noexcept { return duration_s_; }
  // Fro(L) without noise, for a distance in mm.
  [[nodiscard]] double modelDurationS(double L_mm) const noexcept;
  [[nodiscard]] uint64_t ikFailures() const noexcept { return ik_failures_; }

 private:
  // Quintic per axis in time since the plan started: c[0] + c[1] t + ... + c[5] t^5.
  struct Quintic {
    std::array<Vec3, 6> c{};
    // From (p0, v0, a0) to p1 at rest over T seconds. Real-time safe.
    void plan(const Vec3& p0, const Vec3& v0, const Vec3& a0, const Vec3& p1, double T) noexcept;
    // Constant at p. Real-time safe.
    void rest(const Vec3& p) noexcept;
    void eval(double t, Vec3& p, Vec3& v, Vec3& a) const noexcept;
  };
  // The planned hand pose, its velocity and acceleration at `now_ns`. Real-time safe.
  struct PlanSample {
    Pose X;
    Vec3 v = Vec3::Zero(), a = Vec3::Zero();             // tool point (m/s, m/s^2)
    Vec3 w_body = Vec3::Zero(), dw_body = Vec3::Zero();  // hand angular rate (rad/s, rad/s^2)
    bool done = true;                                    // the plan has reached its target
  };
  [[nodiscard]] PlanSample evaluate(int64_t now_ns) const noexcept;
  // Comes to rest at the arm's current state (target = current hand pose). Real-time safe.
  void restHere() noexcept;
  void setJoints(const JointVector& q) noexcept;

  SimArmParams params_;
  ArmKinematics kin_;
  ArmState state_;
  Pose target_;
  // Current plan: quintic per axis from p0 (with v0, a0) to target over duration_s_.
  Vec3 p0_ = Vec3::Zero(), v0_ = Vec3::Zero(), a0_ = Vec3::Zero();
  Vec3 accel_ = Vec3::Zero();
  Quat q0_ = Quat::Identity();
  int64_t t0_ns_ = 0;
  double duration_s_ = 0.0;
  double noise_s_ = 0.0;
  // Position plan of the tool point, and orientation plan as a rotation vector in the chart
  // centred on q0_ (hand orientation = q0_ * exp(r)), re-centred at each (re)plan.
  Quintic pos_plan_, rot_plan_;
  uint64_t ik_failures_ = 0;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
};

}  // namespace tele
