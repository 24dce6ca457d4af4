#include "tele/drivers/sim_arm.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tele/core/clock.hpp"

namespace tele {
namespace {

// A target this close to the current one (position and orientation) is not a new motion.
constexpr double kSamePosition_m = 0.05e-3;
constexpr double kSameAngle_rad = 0.05 * std::numbers::pi / 180.0;
// Largest accepted deviation of a target quaternion's norm from 1.
constexpr double kUnitTolerance = 1e-3;
// Shortest motion duration (s), should the noise draw push Fro(L) towards zero.
constexpr double kMinDuration_s = 0.02;

Mat3 skew(const Vec3& v) noexcept {
  Mat3 S;
  S << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return S;
}

// Rotation vector -> unit quaternion. Real-time safe.
Quat expMap(const Vec3& r) noexcept {
  const double angle = r.norm();
  if (angle < 1e-12) return Quat(1.0, 0.5 * r.x(), 0.5 * r.y(), 0.5 * r.z()).normalized();
  const double s = std::sin(0.5 * angle) / angle;
  return Quat(std::cos(0.5 * angle), s * r.x(), s * r.y(), s * r.z());
}

// Unit quaternion -> rotation vector of the shorter rotation. Real-time safe.
Vec3 logMap(const Quat& q_in) noexcept {
  const Quat q = q_in.w() < 0.0 ? Quat(-q_in.w(), -q_in.x(), -q_in.y(), -q_in.z()) : q_in;
  const Vec3 v = q.vec();
  const double vn = v.norm();
  if (vn < 1e-12) return 2.0 * v / q.w();
  return (2.0 * std::atan2(vn, q.w()) / vn) * v;
}

// Right Jacobian of SO(3): body angular velocity = Jr(r) * dr/dt for R = R0 * exp(r).
Mat3 rightJacobian(const Vec3& r) noexcept {
  const double a = r.norm();
  const Mat3 S = skew(r);
  if (a < 1e-6) return Mat3::Identity() - 0.5 * S + (1.0 / 6.0) * S * S;
  const double a2 = a * a;
  return Mat3::Identity() - ((1.0 - std::cos(a)) / a2) * S + ((a - std::sin(a)) / (a2 * a)) * S * S;
}

}  // namespace

void SimArm::Quintic::plan(const Vec3& p0, const Vec3& v0, const Vec3& a0, const Vec3& p1,
                           double T) noexcept {
  // Boundary conditions p(0)=p0, v(0)=v0, a(0)=a0, p(T)=p1, v(T)=a(T)=0.
  const Vec3 d = p1 - p0;
  const double T2 = T * T, T3 = T2 * T;
  c[0] = p0;
  c[1] = v0;
  c[2] = 0.5 * a0;
  c[3] = (20.0 * d - 12.0 * T * v0 - 3.0 * T2 * a0) / (2.0 * T3);
  c[4] = (-30.0 * d + 16.0 * T * v0 + 3.0 * T2 * a0) / (2.0 * T3 * T);
  c[5] = (12.0 * d - 6.0 * T * v0 - T2 * a0) / (2.0 * T3 * T2);
}

void SimArm::Quintic::rest(const Vec3& p) noexcept {
  c[0] = p;
  for (size_t i = 1; i < c.size(); ++i) c[i].setZero();
}

void SimArm::Quintic::eval(double t, Vec3& p, Vec3& v, Vec3& a) const noexcept {
  // Horner's scheme for the polynomial and its two derivatives.
  p = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0];
  v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1];
  a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2];
}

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
  target_ = state_.X_base_hand;
  pos_plan_.rest(target_.p);
  q0_ = target_.q;
  rot_plan_.rest(Vec3::Zero());
  state_.v_hand_base.setZero();
  accel_.setZero();
  state_.moving = false;
}

// Real-time safe.
SimArm::PlanSample SimArm::evaluate(int64_t now_ns) const noexcept {
  PlanSample s;
  const double t = std::clamp(nsToS(now_ns - t0_ns_), 0.0, duration_s_);
  s.done = !state_.moving || t >= duration_s_;
  // Finished (or never started): exactly at the target, at rest.
  if (s.done) {
    s.X = target_;
    return s;
  }
  // In motion: tool point from its quintic, orientation from the rotation-vector quintic.
  pos_plan_.eval(t, s.X.p, s.v, s.a);
  Vec3 r, dr, ddr;
  rot_plan_.eval(t, r, dr, ddr);
  s.X.q = (q0_ * expMap(r)).normalized();
  const Mat3 Jr = rightJacobian(r);
  s.w_body = Jr * dr;
  s.dw_body = Jr * ddr;  // drops the small dJr/dt * dr term
  return s;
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
  if ((target.p - target_.p).norm() < kSamePosition_m &&
      target.q.angularDistance(target_.q) < kSameAngle_rad) {
    return CommandResult::kUnchanged;
  }

  // Refuse targets without an IK solution within the joint limits, before touching the plan.
  JointVector q_check;
  if (!kin_.inverse(target, state_.q, q_check)) return CommandResult::kUnreachable;

  // Where the arm is now; a motion starting from rest gets a new id and a new noise draw.
  const PlanSample s = evaluate(now_ns);
  if (s.done) {
    ++state_.motion_id;
    noise_s_ = params_.motion_noise_s * noise_(rng_);
  }

  // Duration from the paper's model on the remaining distance, plus this motion's noise.
  const double L_mm = (target.p - s.X.p).norm() * 1e3;
  duration_s_ = std::max(kMinDuration_s, modelDurationS(L_mm) + noise_s_);

  // Replan from the current position, velocity and acceleration so the path stays smooth.
  p0_ = s.X.p;
  v0_ = s.v;
  a0_ = s.a;
  pos_plan_.plan(p0_, v0_, a0_, target.p, duration_s_);
  // Orientation: re-centre the chart on the current orientation, keeping the angular rate.
  q0_ = s.X.q;
  rot_plan_.plan(Vec3::Zero(), s.w_body, s.dw_body, logMap(q0_.conjugate() * target.q),
                 duration_s_);
  t0_ns_ = now_ns;
  target_ = target;
  state_.moving = true;
  return CommandResult::kAccepted;
}

// Real-time safe.
void SimArm::update(int64_t now_ns) noexcept {
  if (!state_.moving) return;
  const PlanSample s = evaluate(now_ns);
  // Joint angles by IK seeded with the current ones (continuity); hold if the path leaves reach.
  JointVector q;
  if (!kin_.inverse(s.X, state_.q, q)) {
    ++ik_failures_;
    restHere();
    return;
  }
  setJoints(q);
  state_.v_hand_base = s.v;
  accel_ = s.a;
  // At the end of the plan: come to rest exactly there.
  if (s.done) restHere();
}

// Real-time safe.
void SimArm::hold(int64_t now_ns) noexcept {
  // Move to where the plan is now (if reachable), then stop there.
  if (state_.moving) {
    const PlanSample s = evaluate(now_ns);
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
