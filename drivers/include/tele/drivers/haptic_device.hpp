// Haptic device interface: 6-DOF stylus pose in, 3-DOF force out, buttons.
//
// A PHANToM/Touch-class device: the stylus pose is measured in the device's own frame, the force
// is rendered in that frame (no torque). Hardware drivers and simulations implement this same
// interface; the master engine calls read() and writeForce() once per haptic tick.
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"
#include "tele/drivers/device_status.hpp"

namespace tele {

struct HapticSample {
  Pose X_device_stylus;                     // stylus pose in the device frame (m, unit quaternion)
  uint32_t buttons = 0;                     // tele::ButtonBits
  DeviceStatus status = DeviceStatus::kOk;  // not ok: the pose and buttons are not to be used
};

class HapticDevice {
 public:
  virtual ~HapticDevice() = default;

  // Opens and calibrates the device. Not real-time; may throw tele::DeviceError.
  virtual void open() {}
  // Releases the device (force off). Not real-time.
  virtual void close() {}
  // Current stylus pose and buttons. Real-time safe.
  virtual HapticSample read(int64_t now_ns) noexcept = 0;
  // Renders `f_device_N` (device frame). Real-time safe.
  virtual DeviceStatus writeForce(const Vec3& f_device_N, int64_t now_ns) noexcept = 0;
  // Largest continuous force the device renders (N).
  [[nodiscard]] virtual double maxForceN() const noexcept = 0;
};

}  // namespace tele
