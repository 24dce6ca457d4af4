#include "tele/drivers/pointer_stylus.hpp"

namespace tele {

PointerStylus::PointerStylus(const PointerStylusParams& params) : params_(params) {
  shared_.write(ui_);
}

void PointerStylus::moveBy(const Vec3& d_device_m) noexcept {
  const double h = params_.workspace_half_m;
  if (!d_device_m.allFinite()) return;
  ui_.X_device_stylus.p =
      (ui_.X_device_stylus.p + d_device_m).cwiseMax(Vec3::Constant(-h)).cwiseMin(Vec3::Constant(h));
  shared_.write(ui_);
}

void PointerStylus::setButtons(uint32_t buttons) noexcept {
  ui_.buttons = buttons;
  shared_.write(ui_);
}

HapticSample PointerStylus::read(int64_t /*now_ns*/) noexcept {
  HapticSample s;
  if (shared_.read(s)) last_read_ = s;
  return last_read_;
}

}  // namespace tele
