// Geometric value types shared by every module.
//
// Frames follow Drake's monogram notation: p_hand_base is the position of the hand in the base
// frame, R_base_sensor rotates sensor-frame vectors into the base frame. SI units throughout
// (m, rad, N, N·m, s) unless a name says otherwise.
#pragma once

#include <Eigen/Geometry>
#include <array>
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

inline constexpr int kArmJoints = 6;
using JointVector = Eigen::Matrix<double, kArmJoints, 1>;

// Button bits of the haptic device (and of the command message).
enum ButtonBits : uint32_t {
  kButtonClutch = 1u << 0,   // held: the slave ignores stylus motion (re-indexing)
  kButtonGripper = 1u << 1,  // held: gripper closed
};

}  // namespace tele
