// A mouse and keyboard standing in for the haptic stylus, behind the HapticDevice interface, so
// that the simulated robot can be operated from a laptop (the operator window's "pointer"
// device, master.device = "pointer").
//
// The window's thread moves the stylus tip and sets the buttons; the haptic loop reads the
// newest state through a mailbox, lock-free, as it would read a device's encoders. The tip stays
// inside the workspace of a desktop stylus (a cube of +-workspace_half_m around the device
// origin), as a real one is stopped by its linkage. The stylus keeps its start orientation: a
// pointer has no wrist. The force the engine renders cannot push a mouse: writeForce() drops it
// (the window shows the force from the engine's display feed).
//
//   tele::PointerStylus stylus;
//   tele::MasterEngine master(profile, stylus);
//   // window thread, on a drag:
//   stylus.moveBy(tele::Vec3(0.001, 0.0, 0.0));
//   stylus.setButtons(tele::kButtonClutch);
#pragma once

#include <cstdint>

#include "tele/drivers/haptic_device.hpp"
#include "tele/threads/mailbox.hpp"

namespace tele {

struct PointerStylusParams {
  double workspace_half_m = 0.12;  // the tip stays within +-this of the origin on each axis
  double max_force_N = 3.3;
};

class PointerStylus final : public HapticDevice {
 public:
  explicit PointerStylus(const PointerStylusParams& params = {});

  // ---- the window's thread (one thread) ----
  // Moves the tip by `d_device_m` (device frame), clamped to the workspace. Real-time safe.
  void moveBy(const Vec3& d_device_m) noexcept;
  // Sets all buttons (tele::ButtonBits). Real-time safe.
  void setButtons(uint32_t buttons) noexcept;
  // The state as the window last set it.
  [[nodiscard]] const HapticSample& state() const noexcept { return ui_; }

  // ---- HapticDevice: the haptic loop ----
  HapticSample read(int64_t now_ns) noexcept override;
  DeviceStatus writeForce(const Vec3& /*f_device_N*/, int64_t /*now_ns*/) noexcept override {
    return DeviceStatus::kOk;
  }
  [[nodiscard]] double maxForceN() const noexcept override { return params_.max_force_N; }

 private:
  PointerStylusParams params_;
  HapticSample ui_;               // the window thread's copy
  Mailbox<HapticSample> shared_;  // window thread -> haptic loop
  HapticSample last_read_;        // the haptic loop's, when a read finds a write in progress
};

}  // namespace tele
