#include "tele/drivers/sim_arm.hpp"

#include <algorithm>
#include <cmath>

namespace tele {
namespace {

// Largest accepted deviation of a target quaternion's norm from 1.
constexpr double kUnitTolerance = 1e-3;

}  // namespace

SimArm::SimArm(const SimArmParams& params)
    : params_(params), kin_(params.geometry), rng_(params.seed) {
  setJoints(params_.geometry.q_home);
  restHere();
}

Pose SimArm::homePose() const noexcept {
  return kin_.forward(params_.geometry.q_home);
}

double SimArm::modelDurationS(double L_mm) const noexcept {
  return params_.motion_a_s_per_mm * L_mm + params_.motion_b_s;
}

void SimArm::setJoints(const JointVector& q) noexcept {
  state_.q = q;
  state_.X_base_hand = kin_.forward(q);
  state_.X_base_sensor = kin_.sensorPose(q);
}

// Real-time safe.
void SimArm::restHere() noexcept {
  planner_.reset(state_.X_base_hand);
  state_.v_hand_base.setZero();
  state_.moving = false;
}

// Real-time safe.
CommandResult SimArm::commandHandPose(const Pose& X_base_hand_target, int64_t now_ns) noexcept {
  // Malformed target: non-finite, or not a unit quaternion.
  const Pose& X = X_base_hand_target;
  if (!X.p.allFinite() || !X.q.coeffs().allFinite() ||
      !(std::abs(X.q.norm() - 1.0) <= kUnitTolerance)) {
    return CommandResult::kInvalid;
  }
  Pose target;
  target.p = X.p;
  target.q = X.q.normalized();

  // The same target as before: nothing to replan.
  if (MotionPlanner::sameTarget(target, planner_.target())) return CommandResult::kUnchanged;

  // Refuse targets without an IK solution within the joint limits, before touching the plan.
  JointVector q_check;
  if (!kin_.inverse(target, state_.q, q_check)) return CommandResult::kUnreachable;

  // Where the arm is now; a motion starting from rest gets a new id and a new noise draw.
  const MotionPlanner::Sample s = planner_.evaluate(now_ns);
  if (s.done) {
    ++state_.motion_id;
    noise_s_ = params_.motion_noise_s * noise_(rng_);
  }

  // Duration from the paper's model on the remaining distance, plus this motion's noise (never
  // below the controller's shortest motion, should the noise draw push it towards zero); the
  // planner replans from the current state so the path stays smooth.
  const double L_mm = (target.p - s.X.p).norm() * 1e3;
  planner_.plan(target, now_ns,
                std::max(MotionPlanner::kMinDurationS, modelDurationS(L_mm) + noise_s_));
  state_.moving = true;
  return CommandResult::kAccepted;
}

// Real-time safe.
void SimArm::update(int64_t now_ns) noexcept {
  if (!state_.moving) return;
  const MotionPlanner::Sample s = planner_.evaluate(now_ns);
  // Joint angles by IK seeded with the current ones (continuity); hold if the path leaves reach.
  JointVector q;
  if (!kin_.inverse(s.X, state_.q, q)) {
    ++ik_failures_;
    restHere();
    return;
  }
  setJoints(q);
  state_.v_hand_base = s.v;
  // At the end of the plan: come to rest exactly there.
  if (s.done) restHere();
}

// Real-time safe.
void SimArm::hold(int64_t now_ns) noexcept {
  // Move to where the plan is now (if reachable), then stop there.
  if (state_.moving) {
    const MotionPlanner::Sample s = planner_.evaluate(now_ns);
    JointVector q;
    if (kin_.inverse(s.X, state_.q, q)) {
      setJoints(q);
    } else {
      ++ik_failures_;
    }
  }
  restHere();
}

}  // namespace tele
