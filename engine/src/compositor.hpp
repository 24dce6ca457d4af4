// The master's headless render target: the newest camera frame beside a simple VR view of the
// arm, composed into one RGB frame buffer by the render stage (multi-thread mode: its own
// thread; single-thread mode: the one thread, between haptic ticks).
//
// Layout: the video area (the camera frame, top-left aligned, up to the maximum size) and, on
// its right, a VR panel of two orthographic views of the work cell and the arm: the side view
// (x right, z up) above the top view (x right, y up), the hand target marked in both. The
// window of issue 5 replaces this buffer; the composition stays the same.
//
// Everything is allocated by the constructor; setVideo() and drawArm() allocate nothing.
//
//   tele::detail::Compositor c(1280, 720, ArmGeometry{}, WorkCell::standard());
//   c.setVideo(decoded_frame);
//   c.drawArm(q, p_target_base);
//   const video::RgbFrame& fb = c.frameBuffer();
#pragma once

#include <cstdint>
#include <vector>

#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/types.hpp"
#include "tele/video/frame.hpp"

namespace tele::detail {

class Compositor {
 public:
  // Throws tele::Error on a non-positive size.
  Compositor(int max_video_width, int max_video_height, const ArmGeometry& geometry,
             const WorkCell& cell);

  // Copies `frame` into the video area (clipped to it). Real-time safe.
  void setVideo(const video::RgbFrame& frame) noexcept;
  // Redraws the VR panel with the arm at joint angles q and the target marked. Real-time safe.
  void drawArm(const JointVector& q, const Vec3& p_target_base) noexcept;

  [[nodiscard]] const video::RgbFrame& frameBuffer() const noexcept { return fb_; }
  [[nodiscard]] int panelX() const noexcept { return panel_x_; }
  [[nodiscard]] int panelSize() const noexcept { return view_px_; }

 private:
  void drawView(int view, const std::array<Vec3, 6>& p_joints, const Vec3& p_target) noexcept;
  void fillRect(int x0, int y0, int x1, int y1, const uint8_t* rgb) noexcept;
  void drawLine(double x0, double y0, double x1, double y1, int half_width,
                const uint8_t* rgb) noexcept;

  video::RgbFrame fb_;
  ArmKinematics kin_;
  std::vector<Box> boxes_;
  int panel_x_ = 0;  // first column of the VR panel
  int view_px_ = 0;  // each view is view_px_ square
};

}  // namespace tele::detail
