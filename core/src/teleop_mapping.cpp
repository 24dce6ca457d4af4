#include "tele/core/teleop_mapping.hpp"

namespace tele {

TeleopMapping::TeleopMapping(const TeleopParams& params, const Pose& X_base_hand_home)
    : params_(params), target_(X_base_hand_home) {
  params_.R_base_device.normalize();
}

void TeleopMapping::anchor(const Pose& X_device_stylus) noexcept {
  anchor_stylus_ = X_device_stylus;
  anchor_hand_ = target_;
  anchored_ = true;
  ++reindex_count_;
}

void TeleopMapping::reanchor(const Pose& X_base_hand) noexcept {
  target_ = X_base_hand;
  anchored_ = false;
}

Pose TeleopMapping::update(const Pose& X_device_stylus, uint32_t buttons) noexcept {
  const bool clutch = (buttons & kButtonClutch) != 0;
  // Clutch held: hold the target; on release, re-anchor so motion resumes without a jump.
  if (clutch) {
    clutched_ = true;
    return target_;
  }
  if (clutched_ || !anchored_) {
    clutched_ = false;
    anchor(X_device_stylus);
    return target_;
  }
  const Quat& R = params_.R_base_device;
  const Vec3 dp_device = X_device_stylus.p - anchor_stylus_.p;
  target_.p = anchor_hand_.p + params_.position_scale * (R * dp_device);
  if (params_.map_orientation) {
    // Stylus rotation since the anchor, expressed in the base frame, applied to the hand.
    const Quat dq_device = X_device_stylus.q * anchor_stylus_.q.conjugate();
    const Quat dq_base = R * dq_device * R.conjugate();
    target_.q = (dq_base * anchor_hand_.q).normalized();
  }
  return target_;
}

}  // namespace tele
