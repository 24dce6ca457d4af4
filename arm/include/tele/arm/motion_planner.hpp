// The arm controller's trajectory law (see sim_arm.hpp): how a commanded hand pose is reached.
//
// The tool point follows a quintic in time per axis, from the current position, velocity and
// acceleration to the target at rest; the orientation follows a quintic of the rotation vector in
// a chart centred on the orientation at the (re)plan, so it starts with the current angular rate
// and ends at rest. A new target mid-motion replans from the state at that instant, so streamed
// targets give a path with continuous position, velocity and acceleration.
//
// SimArm drives its joints along this plan. The master runs the same law as a predictor of the
// real arm: a replica fed with the commands delayed by the link, and a duration from its own
// motion-time model. Fed the same targets at the same times with the same durations, both give
// the same hand positions.
//
//   tele::MotionPlanner planner(arm.homePose());
//   if (!tele::MotionPlanner::sameTarget(target, planner.target()))
//     planner.plan(target, now_ns, model.durationS(L_mm));
//   const tele::MotionPlanner::Sample s = planner.evaluate(now_ns);  // s.X, s.v, s.done
#pragma once

#include <array>
#include <cstdint>

#include "tele/core/types.hpp"

namespace tele {

class MotionPlanner {
 public:
  struct Sample {
    Pose X;
    Vec3 v = Vec3::Zero(), a = Vec3::Zero();             // tool point (m/s, m/s^2)
    Vec3 w_body = Vec3::Zero(), dw_body = Vec3::Zero();  // hand angular rate (rad/s, rad/s^2)
    bool done = true;                                    // at rest at the target
  };

  // The controller's shortest motion (s): SimArm plans no motion shorter, however short Fro(L) and
  // its noise make it, and a replica of the arm uses the same floor.
  static constexpr double kMinDurationS = 0.02;

  // At rest at `at_rest`, not active.
  explicit MotionPlanner(const Pose& at_rest = Pose{});

  // At rest at `at` (its target becomes `at`); active() turns false. startNs() and durationS()
  // keep the values of the latest plan. Real-time safe.
  void reset(const Pose& at) noexcept;
  // Replans from the state at now_ns (position, velocity, acceleration, orientation and angular
  // rate) to `target` (unit quaternion: the caller normalises) over duration_s (> 0) seconds.
  // Real-time safe.
  void plan(const Pose& target, int64_t now_ns, double duration_s) noexcept;
  // The planned state at now_ns, clamped to the plan's span: before startNs() the state at the
  // plan's start, from endNs() on (or when not active) exactly the target at rest. Real-time safe.
  [[nodiscard]] Sample evaluate(int64_t now_ns) const noexcept;

  [[nodiscard]] const Pose& target() const noexcept { return target_; }
  // Planned at least once and not reset since (it stays active after endNs()).
  [[nodiscard]] bool active() const noexcept { return active_; }
  // Start (ns, the caller's clock) and duration (s) of the latest (re)plan; 0 before any plan.
  [[nodiscard]] int64_t startNs() const noexcept { return t0_ns_; }
  [[nodiscard]] double durationS() const noexcept { return duration_s_; }
  // The first instant (ns) at which evaluate() is done: startNs() + durationS(), rounded up.
  [[nodiscard]] int64_t endNs() const noexcept { return t_end_ns_; }

  // The arm's "same target" rule: positions within 0.05 mm and orientations within 0.05 deg are
  // the same target, and commanding it again changes nothing. Real-time safe.
  [[nodiscard]] static bool sameTarget(const Pose& a, const Pose& b) noexcept;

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

  Pose target_;
  // Orientation plan as a rotation vector in the chart centred on q0_ (hand orientation =
  // q0_ * exp(r)), re-centred at each (re)plan; position plan of the tool point.
  Quat q0_ = Quat::Identity();
  Quintic pos_plan_, rot_plan_;
  int64_t t0_ns_ = 0, t_end_ns_ = 0;
  double duration_s_ = 0.0;
  bool active_ = false;
};

}  // namespace tele
