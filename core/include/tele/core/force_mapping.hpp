// Slave -> master force mapping: a wrench measured by the force-torque sensor (sensor frame) to
// the force the haptic device renders (device frame).
//
// Rotates the force into the robot base frame with the sensor's orientation at sensing time,
// then into the device frame; scales it; drops the torque (a PHANToM-class stylus renders 3-DOF
// force only); clamps its magnitude to the device's maximum; limits its rate of change.
//
//   tele::ForceMapping fm(params);
//   Vec3 f_device = fm.map(wrench_sensor, R_base_sensor, dt_s);   // real-time safe
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"

namespace tele {

struct ForceMappingParams {
  double force_scale = 0.25;               // device N per sensor N
  double max_force_N = 3.3;                // Touch-class stylus continuous maximum
  double max_force_rate_N_per_s = 2000.0;  // 0: unlimited
  Quat R_base_device = Quat::Identity();   // device frame in the base frame (as for motion)
};

// `to`, or the point `max_step` from `from` towards it when `to` is farther: one tick of a rate
// limit. Real-time safe.
[[nodiscard]] inline Vec3 stepToward(const Vec3& from, const Vec3& to, double max_step) noexcept {
  const Vec3 d = to - from;
  const double n = d.norm();
  return n <= max_step ? to : Vec3(from + d * (max_step / n));
}

class ForceMapping {
 public:
  explicit ForceMapping(const ForceMappingParams& params);

  // Device-frame force for this measured wrench; `dt_s` is the time since the previous call
  // (for the rate limit). Real-time safe.
  Vec3 map(const Wrench& w_sensor, const Quat& R_base_sensor, double dt_s) noexcept;
  // Ramp the output towards zero at the rate limit (no sample to render). Real-time safe.
  Vec3 fadeToZero(double dt_s) noexcept;
  // The same at the faster of the rate limit and `min_rate_N_per_s`, so that a fade can be
  // made to end in a given time whatever the rate limit. Real-time safe.
  Vec3 fadeToZero(double dt_s, double min_rate_N_per_s) noexcept;

  [[nodiscard]] const Vec3& last() const noexcept { return last_; }
  [[nodiscard]] uint64_t clampCount() const noexcept { return clamped_; }
  [[nodiscard]] uint64_t rateLimitCount() const noexcept { return rate_limited_; }

 private:
  Vec3 limitRate(const Vec3& wanted, double dt_s, double rate_N_per_s) noexcept;

  ForceMappingParams params_;
  Quat R_device_base_;
  Vec3 last_ = Vec3::Zero();
  uint64_t clamped_ = 0;
  uint64_t rate_limited_ = 0;
};

}  // namespace tele
