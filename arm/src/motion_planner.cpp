#include "tele/arm/motion_planner.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "tele/core/clock.hpp"

namespace tele {
namespace {

// A target this close to the current one (position and orientation) is not a new motion.
constexpr double kSamePosition_m = 0.05e-3;
constexpr double kSameAngle_rad = 0.05 * std::numbers::pi / 180.0;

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

void MotionPlanner::Quintic::plan(const Vec3& p0, const Vec3& v0, const Vec3& a0, const Vec3& p1,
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

void MotionPlanner::Quintic::rest(const Vec3& p) noexcept {
  c[0] = p;
  for (size_t i = 1; i < c.size(); ++i) c[i].setZero();
}

void MotionPlanner::Quintic::eval(double t, Vec3& p, Vec3& v, Vec3& a) const noexcept {
  // Horner's scheme for the polynomial and its two derivatives.
  p = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0];
  v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1];
  a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2];
}

MotionPlanner::MotionPlanner(const Pose& at_rest) {
  reset(at_rest);
}

// Real-time safe.
void MotionPlanner::reset(const Pose& at) noexcept {
  target_ = at;
  pos_plan_.rest(at.p);
  q0_ = at.q;
  rot_plan_.rest(Vec3::Zero());
  active_ = false;
}

// Real-time safe.
void MotionPlanner::plan(const Pose& target, int64_t now_ns, double duration_s) noexcept {
  // Replan from the current position, velocity and acceleration so the path stays smooth.
  const Sample s = evaluate(now_ns);
  pos_plan_.plan(s.X.p, s.v, s.a, target.p, duration_s);
  // Orientation: re-centre the chart on the current orientation, keeping the angular rate.
  q0_ = s.X.q;
  rot_plan_.plan(Vec3::Zero(), s.w_body, s.dw_body, logMap(q0_.conjugate() * target.q), duration_s);
  t0_ns_ = now_ns;
  duration_s_ = duration_s;
  target_ = target;
  active_ = true;
  // The first ns at which evaluate() sees t >= duration_s: start from the rounded-up count and
  // correct by the last bit, so that endNs() and evaluate() agree exactly.
  auto n = static_cast<int64_t>(std::ceil(duration_s * 1e9));
  while (n > 0 && nsToS(n - 1) >= duration_s) --n;
  while (nsToS(n) < duration_s) ++n;
  t_end_ns_ = now_ns + n;
}

// Real-time safe.
MotionPlanner::Sample MotionPlanner::evaluate(int64_t now_ns) const noexcept {
  Sample s;
  const double t = std::clamp(nsToS(now_ns - t0_ns_), 0.0, duration_s_);
  s.done = !active_ || t >= duration_s_;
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
bool MotionPlanner::sameTarget(const Pose& a, const Pose& b) noexcept {
  return (a.p - b.p).norm() < kSamePosition_m && a.q.angularDistance(b.q) < kSameAngle_rad;
}

}  // namespace tele
