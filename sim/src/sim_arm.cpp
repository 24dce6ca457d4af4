#include "tele/sim/sim_arm.hpp"

#include <algorithm>
#include <cmath>

#include "tele/core/clock.hpp"

namespace tele {
namespace {

// Largest accepted deviation of a target quaternion's norm from 1.
constexpr double kUnitTolerance = 1e-3;
// Points a plan is sampled at to find its peak speeds.
constexpr int kSpeedSamples = 24;
// Most times one plan is stretched to meet the speed limits.
constexpr int kMaxStretches = 8;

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
  double duration_s = std::max(MotionPlanner::kMinDurationS, modelDurationS(L_mm) + noise_s_);
  planner_.plan(target, now_ns, duration_s);

  // Speed limits: stretch the plan in time until its peak speeds keep within kPlanSpeedShare of
  // them (replanning at the same instant starts from the same state). Peak speed falls as the
  // duration grows, in proportion for a motion from rest; a bounded number of tries, and the
  // slave's measured check covers what remains.
  planPeakSpeeds(now_ns, planned_hand_speed_, planned_joint_speed_);
  bool slowed = false;
  for (int i = 0; i < kMaxStretches; ++i) {
    double over = 0.0;
    if (max_hand_speed_m_per_s_ > 0.0) {
      over = std::max(over, planned_hand_speed_ / (kPlanSpeedShare * max_hand_speed_m_per_s_));
    }
    if (max_joint_speed_rad_per_s_ > 0.0) {
      over = std::max(over, planned_joint_speed_ / (kPlanSpeedShare * max_joint_speed_rad_per_s_));
    }
    if (over <= 1.0) break;
    duration_s *= std::max(over, 1.05);
    planner_.plan(target, now_ns, duration_s);
    planPeakSpeeds(now_ns, planned_hand_speed_, planned_joint_speed_);
    slowed = true;
  }
  if (slowed) ++slowed_plans_;
  state_.moving = true;
  return CommandResult::kAccepted;
}

void SimArm::setSpeedLimits(double max_hand_speed_m_per_s, double max_joint_speed_rad_per_s) {
  max_hand_speed_m_per_s_ = std::max(0.0, max_hand_speed_m_per_s);
  max_joint_speed_rad_per_s_ = std::max(0.0, max_joint_speed_rad_per_s);
}

// Real-time safe: a fixed number of plan evaluations and IK solutions.
void SimArm::planPeakSpeeds(int64_t now_ns, double& hand_m_per_s,
                            double& joint_rad_per_s) const noexcept {
  hand_m_per_s = 0.0;
  joint_rad_per_s = 0.0;
  const int64_t span_ns = planner_.endNs() - now_ns;
  if (span_ns <= 0) return;
  const double dt_s = nsToS(span_ns) / kSpeedSamples;
  JointVector q_prev = state_.q;
  bool have_prev = true;
  for (int i = 0; i <= kSpeedSamples; ++i) {
    const int64_t t = now_ns + span_ns * i / kSpeedSamples;
    const MotionPlanner::Sample s = planner_.evaluate(t);
    hand_m_per_s = std::max(hand_m_per_s, s.v.norm());
    // Joint speed between consecutive points, by IK along the path seeded with the last point.
    JointVector q;
    if (!kin_.inverse(s.X, q_prev, q)) {
      have_prev = false;
      continue;
    }
    if (have_prev && i > 0) {
      joint_rad_per_s = std::max(joint_rad_per_s, (q - q_prev).cwiseAbs().maxCoeff() / dt_s);
    }
    q_prev = q;
    have_prev = true;
  }
}

// Real-time safe.
DeviceStatus SimArm::update(int64_t now_ns) noexcept {
  if (!state_.moving) return DeviceStatus::kOk;
  const MotionPlanner::Sample s = planner_.evaluate(now_ns);
  // Joint angles by IK seeded with the current ones (continuity); hold if the path leaves reach.
  JointVector q;
  if (!kin_.inverse(s.X, state_.q, q)) {
    ++ik_failures_;
    restHere();
    return DeviceStatus::kOk;  // the arm is where it says: held, not faulted
  }
  setJoints(q);
  state_.v_hand_base = s.v;
  // At the end of the plan: come to rest exactly there.
  if (s.done) restHere();
  return DeviceStatus::kOk;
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
