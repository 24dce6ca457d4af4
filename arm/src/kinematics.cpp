#include "tele/arm/kinematics.hpp"

#include <cmath>
#include <numbers>

// Joint conventions (all angles in rad, zero configuration = arm straight up):
//   joint 1: yaw about the base z axis, at the base origin;
//   joint 2: shoulder pitch about the (yawed) y axis, base_height_m above the origin; q2 > 0 leans
//            the upper arm from vertical towards +x;
//   joint 3: elbow pitch about the same y axis, upper_arm_m along the upper arm;
//   joints 4, 5, 6: spherical wrist at forearm_m along the forearm, R_wrist = Rz(q4) Ry(q5) Rz(q6)
//            in the forearm frame (roll about the forearm, pitch, roll about the flange z).
// The flange (sensor frame) is wrist_to_flange_m along its own z from the wrist centre, the hand's
// tool point tool_length_m further along the same axis; the hand and sensor frames share the
// flange orientation.

namespace tele {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
// Below this horizontal distance (m) the wrist centre is on the joint 1 axis: q1 is free.
constexpr double kShoulderSingular = 1e-9;
// Below this |sin q5| the wrist is singular: only q4 + q6 (or q4 - q6) is defined.
constexpr double kWristSingular = 1e-6;
// Largest position error (m) of an accepted IK solution; a guard against degenerate branches.
constexpr double kIkCheckTol = 1e-6;

// Flange orientation and wrist-centre position for joint angles q. Real-time safe.
void flangeFrame(const ArmGeometry& g, const JointVector& q, Mat3& R_base_flange,
                 Vec3& p_wrist_base) noexcept {
  const Mat3 R1 = rotZ(q[0]);
  const Mat3 R02 = R1 * rotY(q[1]);
  const Mat3 R03 = R1 * rotY(q[1] + q[2]);
  p_wrist_base =
      Vec3(0.0, 0.0, g.base_height_m) + g.upper_arm_m * R02.col(2) + g.forearm_m * R03.col(2);
  R_base_flange = R03 * rotZ(q[3]) * rotY(q[4]) * rotZ(q[5]);
}

// The 2π-equivalent of `a` within [lo, hi] nearest to `seed`; false when none is. Real-time safe.
bool nearestInLimits(double a, double seed, double lo, double hi, double& out) noexcept {
  bool found = false;
  double best_d = 0.0;
  for (int k = -2; k <= 2; ++k) {
    const double c = a + kTwoPi * static_cast<double>(k);
    if (c < lo || c > hi) continue;
    const double d = std::abs(c - seed);
    if (!found || d < best_d) {
      found = true;
      best_d = d;
      out = c;
    }
  }
  return found;
}

// Angle wrapped to (-π, π].
double wrapPi(double a) noexcept {
  return std::remainder(a, kTwoPi);
}

}  // namespace

ArmKinematics::ArmKinematics(const ArmGeometry& g) : g_(g) {}

Pose ArmKinematics::forward(const JointVector& q) const noexcept {
  Mat3 R;
  Vec3 p_wrist;
  flangeFrame(g_, q, R, p_wrist);
  Pose X;
  X.p = p_wrist + (g_.wrist_to_flange_m + g_.tool_length_m) * R.col(2);
  X.q = Quat(R);
  return X;
}

Pose ArmKinematics::sensorPose(const JointVector& q) const noexcept {
  Mat3 R;
  Vec3 p_wrist;
  flangeFrame(g_, q, R, p_wrist);
  Pose X;
  X.p = p_wrist + g_.wrist_to_flange_m * R.col(2);
  X.q = Quat(R);
  return X;
}

bool ArmKinematics::withinLimits(const JointVector& q) const noexcept {
  return q.allFinite() && (q.array() >= g_.q_min.array()).all() &&
         (q.array() <= g_.q_max.array()).all();
}

// Real-time safe: fixed-size Eigen only, at most 8 candidate solutions.
bool ArmKinematics::inverse(const Pose& X_base_hand, const JointVector& q_seed,
                            JointVector& q_out) const noexcept {
  if (!X_base_hand.p.allFinite() || !X_base_hand.q.coeffs().allFinite()) return false;
  if (!(X_base_hand.q.norm() > 0.5)) return false;
  const Mat3 R = X_base_hand.q.normalized().toRotationMatrix();

  // Wrist centre: back from the tool point along the flange z axis.
  const Vec3 p_wrist = X_base_hand.p - (g_.wrist_to_flange_m + g_.tool_length_m) * R.col(2);
  const double wx = p_wrist.x(), wy = p_wrist.y(), wz = p_wrist.z() - g_.base_height_m;
  const double r_xy = std::hypot(wx, wy);

  // Elbow angle from the law of cosines, shared by every branch.
  const double a = g_.upper_arm_m, b = g_.forearm_m;
  const double c3 = (r_xy * r_xy + wz * wz - a * a - b * b) / (2.0 * a * b);
  if (!(std::abs(c3) <= 1.0 + 1e-12)) return false;
  const double q3_abs = std::acos(std::fmin(1.0, std::fmax(-1.0, c3)));

  // Base solutions: facing the wrist centre, or facing away and leaning back over the shoulder.
  const double q1_front = r_xy < kShoulderSingular ? q_seed[0] : std::atan2(wy, wx);
  const double base_q1[2] = {q1_front, q1_front + kPi};
  const double base_r[2] = {r_xy, -r_xy};

  bool found = false;
  double best_d2 = 0.0;
  JointVector best = q_seed;
  JointVector cand;
  for (int ib = 0; ib < 2; ++ib) {
    if (!nearestInLimits(wrapPi(base_q1[ib]), q_seed[0], g_.q_min[0], g_.q_max[0], cand[0])) {
      continue;
    }
    for (int ie = 0; ie < 2; ++ie) {
      // Shoulder and elbow from the planar two-link problem in the arm's vertical plane.
      const double q3 = ie == 0 ? q3_abs : -q3_abs;
      const double q2 =
          std::atan2(base_r[ib], wz) - std::atan2(b * std::sin(q3), a + b * std::cos(q3));
      if (!nearestInLimits(wrapPi(q2), q_seed[1], g_.q_min[1], g_.q_max[1], cand[1])) continue;
      if (!nearestInLimits(q3, q_seed[2], g_.q_min[2], g_.q_max[2], cand[2])) continue;

      // Wrist rotation left for joints 4-6 (ZYZ Euler angles of M).
      const Mat3 M = (rotZ(cand[0]) * rotY(cand[1] + cand[2])).transpose() * R;
      const double s5 = std::hypot(M(0, 2), M(1, 2));
      double w4[2], w5[2], w6[2];
      int n_wrist = 2;
      if (s5 < kWristSingular) {
        // Singular wrist: keep q4 from the seed, solve q5, q6 from the rest of the rotation.
        const Mat3 Mr = rotZ(q_seed[3]).transpose() * M;
        w4[0] = q_seed[3];
        w5[0] = std::atan2(Mr(0, 2), Mr(2, 2));
        w6[0] = std::atan2(Mr(1, 0), Mr(1, 1));
        n_wrist = 1;
      } else {
        // Regular wrist: q4 from the flange z axis in the forearm frame, q6 from the flange x, y
        // axes seen from the forearm z; the flipped wrist is (q4+π, -q5, q6+π).
        w4[0] = std::atan2(M(1, 2), M(0, 2));
        w5[0] = std::atan2(s5, M(2, 2));
        w6[0] = std::atan2(M(2, 1), -M(2, 0));
        w4[1] = wrapPi(w4[0] + kPi);
        w5[1] = -w5[0];
        w6[1] = wrapPi(w6[0] + kPi);
      }
      for (int iw = 0; iw < n_wrist; ++iw) {
        if (!nearestInLimits(w4[iw], q_seed[3], g_.q_min[3], g_.q_max[3], cand[3])) continue;
        if (!nearestInLimits(w5[iw], q_seed[4], g_.q_min[4], g_.q_max[4], cand[4])) continue;
        if (!nearestInLimits(w6[iw], q_seed[5], g_.q_min[5], g_.q_max[5], cand[5])) continue;
        // Keep the candidate nearest to the seed (plain joint-space distance).
        const double d2 = (cand - q_seed).squaredNorm();
        if (!found || d2 < best_d2) {
          found = true;
          best_d2 = d2;
          best = cand;
        }
      }
    }
  }
  if (!found) return false;

  // Guard: the chosen solution must reproduce the target (it always does unless degenerate).
  if ((forward(best).p - X_base_hand.p).norm() > kIkCheckTol) return false;
  q_out = best;
  return true;
}

std::array<Vec3, 6> ArmKinematics::jointPositions(const JointVector& q) const noexcept {
  const Mat3 R1 = rotZ(q[0]);
  const Vec3 p_shoulder(0.0, 0.0, g_.base_height_m);
  const Vec3 p_elbow = p_shoulder + g_.upper_arm_m * (R1 * rotY(q[1])).col(2);
  const Vec3 p_wrist = p_elbow + g_.forearm_m * (R1 * rotY(q[1] + q[2])).col(2);
  return {Vec3::Zero(), p_shoulder, p_elbow, p_wrist, sensorPose(q).p, forward(q).p};
}

}  // namespace tele
