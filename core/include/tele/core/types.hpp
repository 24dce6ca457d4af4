// Geometric value types shared by every module.
//
// Frames follow Drake's monogram notation: p_hand_base is the position of the hand in the base
// frame, R_base_sensor rotates sensor-frame vectors into the base frame. SI units throughout
// (m, rad, N, N·m, s) unless a name says otherwise.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>

namespace tele {

using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Quaterniond;
using Mat3 = Eigen::Matrix3d;

// A rigid pose: position and orientation of a frame in a parent frame.
struct Pose {
  Vec3 p = Vec3::Zero();
  Quat q = Quat::Identity();
};

// Force and torque, both expressed in one frame.
struct Wrench {
  Vec3 force_N = Vec3::Zero();
  Vec3 torque_Nm = Vec3::Zero();
};

// Rotation matrices about the z and y axes by `a` rad. Real-time safe.
inline Mat3 rotZ(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  return R;
}
inline Mat3 rotY(double a) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c;
  return R;
}

inline constexpr int kArmJoints = 6;
using JointVector = Eigen::Matrix<double, kArmJoints, 1>;

// Button bits of the haptic device (and of the command message).
enum ButtonBits : uint32_t {
  kButtonClutch = 1u << 0,   // held: the slave ignores stylus motion (re-indexing)
  kButtonGripper = 1u << 1,  // held: gripper closed
};

}  // namespace tele
