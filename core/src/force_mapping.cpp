#include "tele/core/force_mapping.hpp"

#include <algorithm>

namespace tele {

ForceMapping::ForceMapping(const ForceMappingParams& params)
    : params_(params), R_device_base_(params.R_base_device.normalized().conjugate()) {}

Vec3 ForceMapping::limitRate(const Vec3& wanted, double dt_s, double rate_N_per_s) noexcept {
  // !(dt_s > 0) also catches a NaN dt, which would otherwise latch NaN into last_ for good.
  if (!(rate_N_per_s > 0.0) || !(dt_s > 0.0)) return wanted;
  const Vec3 out = stepToward(last_, wanted, rate_N_per_s * dt_s);
  if (out != wanted) ++rate_limited_;
  return out;
}

Vec3 ForceMapping::map(const Wrench& w_sensor, const Quat& R_base_sensor, double dt_s) noexcept {
  // Sensor frame -> base frame -> device frame, scaled; the torque is not renderable.
  Vec3 f = params_.force_scale * (R_device_base_ * (R_base_sensor * w_sensor.force_N));
  if (!f.allFinite()) f.setZero();
  // Clamp the magnitude, keeping the direction.
  const double n = f.norm();
  if (n > params_.max_force_N) {
    f *= params_.max_force_N / n;
    ++clamped_;
  }
  last_ = limitRate(f, dt_s, params_.max_force_rate_N_per_s);
  return last_;
}

Vec3 ForceMapping::fadeToZero(double dt_s) noexcept {
  last_ = limitRate(Vec3::Zero(), dt_s, params_.max_force_rate_N_per_s);
  return last_;
}

Vec3 ForceMapping::fadeToZero(double dt_s, double min_rate_N_per_s) noexcept {
  // No rate limit (0) stays unlimited; otherwise the faster of the two rates.
  const double limit = params_.max_force_rate_N_per_s;
  const double rate = limit <= 0.0 ? 0.0 : std::max(limit, min_rate_N_per_s);
  last_ = limitRate(Vec3::Zero(), dt_s, rate);
  return last_;
}

}  // namespace tele
