#include "compositor.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "tele/core/error.hpp"

namespace tele::detail {

namespace {

constexpr uint8_t kBackground[3] = {28, 32, 40};
constexpr uint8_t kGrid[3] = {44, 50, 62};
constexpr uint8_t kTable[3] = {120, 92, 60};
constexpr uint8_t kObject[3] = {70, 130, 200};
constexpr uint8_t kArm[3] = {235, 140, 40};
constexpr uint8_t kJoint[3] = {240, 240, 240};
constexpr uint8_t kTarget[3] = {80, 220, 120};

// Both views show this square of the work cell (m): x from -0.15, and z (side) or y (top).
constexpr double kViewSpan_m = 1.0;
constexpr double kViewX0_m = -0.15;
constexpr double kSideZ0_m = -0.15;
constexpr double kTopY0_m = -0.5;

}  // namespace

Compositor::Compositor(int max_video_width, int max_video_height, const ArmGeometry& geometry,
                       const WorkCell& cell)
    : kin_(geometry), boxes_(cell.boxes) {
  if (max_video_width <= 0 || max_video_height <= 0) {
    throw Error("compositor: video size must be positive");
  }
  view_px_ = std::max(16, (max_video_height / 2) & ~1);
  panel_x_ = max_video_width;
  fb_ = video::RgbFrame(max_video_width + view_px_, std::max(max_video_height, 2 * view_px_));
  std::memset(fb_.data(), 0, fb_.sizeBytes());
}

void Compositor::setVideo(const video::RgbFrame& frame) noexcept {
  // Row by row: the source stride and the buffer's differ.
  const int w = std::min(frame.width(), panel_x_);
  const int h = std::min(frame.height(), fb_.height());
  for (int y = 0; y < h; ++y) {
    std::memcpy(fb_.row(y), frame.row(y), static_cast<size_t>(w) * video::kRgbBytesPerPixel);
  }
}

void Compositor::drawArm(const JointVector& q, const Vec3& p_target_base) noexcept {
  const std::array<Vec3, 6> p = kin_.jointPositions(q);
  drawView(0, p, p_target_base);
  drawView(1, p, p_target_base);
}

void Compositor::drawView(int view, const std::array<Vec3, 6>& p_joints,
                          const Vec3& p_target) noexcept {
  const int y_off = view * view_px_;
  const double px_per_m = view_px_ / kViewSpan_m;
  // View 0 maps (x, z), view 1 maps (x, y); image rows grow downwards.
  auto toPx = [&](const Vec3& p, double& u, double& v) {
    const double vertical = view == 0 ? p.z() - kSideZ0_m : p.y() - kTopY0_m;
    u = panel_x_ + (p.x() - kViewX0_m) * px_per_m;
    v = y_off + view_px_ - vertical * px_per_m;
  };
  fillRect(panel_x_, y_off, panel_x_ + view_px_, y_off + view_px_, kBackground);
  // A 10 cm grid gives the operator a scale.
  for (double g = 0.0; g <= kViewSpan_m + 1e-9; g += 0.1) {
    const int c = panel_x_ + static_cast<int>(g * px_per_m);
    const int r = y_off + static_cast<int>(g * px_per_m);
    fillRect(c, y_off, c + 1, y_off + view_px_, kGrid);
    fillRect(panel_x_, r, panel_x_ + view_px_, r + 1, kGrid);
  }
  // The work cell's boxes as their outline in this projection (the table first).
  for (size_t i = 0; i < boxes_.size(); ++i) {
    const Box& b = boxes_[i];
    double u0, v0, u1, v1;
    toPx(b.center_base - b.half_extents_m, u0, v0);
    toPx(b.center_base + b.half_extents_m, u1, v1);
    fillRect(static_cast<int>(std::min(u0, u1)), static_cast<int>(std::min(v0, v1)),
             static_cast<int>(std::max(u0, u1)) + 1, static_cast<int>(std::max(v0, v1)) + 1,
             i == 0 ? kTable : kObject);
  }
  // The arm as thick segments between its joints, then the joints and the target.
  for (size_t i = 0; i + 1 < p_joints.size(); ++i) {
    double u0, v0, u1, v1;
    toPx(p_joints[i], u0, v0);
    toPx(p_joints[i + 1], u1, v1);
    drawLine(u0, v0, u1, v1, i < 3 ? 3 : 2, kArm);
  }
  for (const Vec3& pj : p_joints) {
    double u, v;
    toPx(pj, u, v);
    fillRect(static_cast<int>(u) - 2, static_cast<int>(v) - 2, static_cast<int>(u) + 3,
             static_cast<int>(v) + 3, kJoint);
  }
  double ut, vt;
  toPx(p_target, ut, vt);
  drawLine(ut - 6, vt, ut + 6, vt, 0, kTarget);
  drawLine(ut, vt - 6, ut, vt + 6, 0, kTarget);
}

void Compositor::fillRect(int x0, int y0, int x1, int y1, const uint8_t* rgb) noexcept {
  // Clipped to the VR panel, so nothing ever draws over the video.
  x0 = std::clamp(x0, panel_x_, fb_.width());
  x1 = std::clamp(x1, panel_x_, fb_.width());
  y0 = std::clamp(y0, 0, 2 * view_px_);
  y1 = std::clamp(y1, 0, 2 * view_px_);
  for (int y = y0; y < y1; ++y) {
    uint8_t* px = fb_.row(y) + static_cast<size_t>(x0) * video::kRgbBytesPerPixel;
    for (int x = x0; x < x1; ++x, px += video::kRgbBytesPerPixel) {
      px[0] = rgb[0];
      px[1] = rgb[1];
      px[2] = rgb[2];
    }
  }
}

void Compositor::drawLine(double x0, double y0, double x1, double y1, int half_width,
                          const uint8_t* rgb) noexcept {
  // Half-pixel steps along the segment, a square brush at each.
  const double len = std::hypot(x1 - x0, y1 - y0);
  if (!std::isfinite(len)) return;
  const int steps = std::min(4096, static_cast<int>(len * 2.0) + 1);
  for (int i = 0; i <= steps; ++i) {
    const double t = static_cast<double>(i) / steps;
    const int x = static_cast<int>(x0 + t * (x1 - x0));
    const int y = static_cast<int>(y0 + t * (y1 - y0));
    fillRect(x - half_width, y - half_width, x + half_width + 1, y + half_width + 1, rgb);
  }
}

}  // namespace tele::detail
