// Simulated pan/tilt/zoom camera behind the Camera interface: a software renderer of the work
// cell and the arm, for the slave's video stream when no real camera is attached.
//
// A perspective pinhole camera is mounted at a fixed point of the base frame (default 1.1, 0.6,
// 0.6 m, its home direction looking at 0.4, 0, 0.05 m); pan and tilt rotate it about the mount,
// zoom changes the horizontal field of view (20°..70° by default). Each capture rasterises the
// scene with a z-buffer (flat Lambert shading: one directional light plus ambient): a room
// (floor, walls, ceiling), the work cell's boxes (the table in procedural wood, the others in
// flat colours), and the arm as shaded boxes and prisms between its joint positions, from
// ArmKinematics applied to the arm's current joint angles, with the force-torque sensor and a
// two-finger gripper at the flange. Seeded Gaussian sensor noise is added to every pixel, so
// frames differ like a real camera's and JPEG sizes behave alike. In follow-hand mode pan and
// tilt turn towards the hand at a limited rate, keeping it near the image centre.
//
// Every buffer (z-buffer, textures, noise, face lists) is allocated in the constructor; capture()
// allocates nothing. A 1280x720 frame takes a few milliseconds on one core.
//
//   tele::SimCamera cam(arm, cell, tele::SimCameraParams{});   // 1280x720 at 30 Hz
//   std::vector<uint8_t> rgb(1280 * 720 * 3);
//   cam.capture(tele::nowNs(), {rgb.data(), 1280, 720, 1280 * 3});
//   cam.zoomSteps(+2);
//   cam.setFollowHand(true);
#pragma once

#include <array>
#include <memory>

#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/types.hpp"
#include "tele/drivers/camera.hpp"
#include "tele/drivers/robot_arm.hpp"

namespace tele {

struct SimCameraParams {
  CameraFormat format;                          // any size from 16x16 to 3840x2160
  Vec3 p_mount_base = Vec3(1.1, 0.6, 0.6);      // optical centre
  Vec3 p_look_at_base = Vec3(0.4, 0.0, 0.05);   // home direction: pan = tilt = 0
  double hfov_rad = 1.0471975511965976;         // initial horizontal field of view (60°)
  double hfov_min_rad = 0.3490658503988659;     // 20°: fully zoomed in
  double hfov_max_rad = 1.2217304763960306;     // 70°: fully zoomed out
  double zoom_step = 1.15;                      // field of view divided by this per step in
  double pan_step_rad = 0.03490658503988659;    // 2°
  double tilt_step_rad = 0.03490658503988659;   // 2°
  double pan_limit_rad = 2.9670597283903604;    // |pan| <= 170°
  double tilt_min_rad = -0.9;                   // from the home direction; the view's elevation
  double tilt_max_rad = 0.9;                    // is also kept within ±85°
  double follow_rate_rad_per_s = 1.5;           // pan/tilt speed limit in follow-hand mode
  ArmGeometry geometry;                         // must match the arm's
  double gripper_opening_m = 0.04;              // gap between the fingers
  Vec3 light_dir_base = Vec3(0.35, 0.25, 1.0);  // towards the light (normalised on use)
  double ambient = 0.35;                        // light on faces turned away
  double diffuse = 0.65;                        // added at normal incidence
  double noise_sigma = 2.0;                     // sensor noise, standard deviation in 8-bit levels
  uint64_t seed = 3;                            // sensor noise sequence
};

class SimCamera final : public Camera {
 public:
  // Resolutions the benchmarks and tests cover; any size within the range above renders.
  static constexpr std::array<std::array<int, 2>, 3> kStandardResolutions{
      {{640, 480}, {1280, 720}, {1920, 1080}}};

  // `arm` and `cell` must outlive the camera. Allocates every buffer; throws tele::DeviceError on
  // a bad format or parameters.
  SimCamera(const RobotArm& arm, const WorkCell& cell, const SimCameraParams& params);
  ~SimCamera() override;
  SimCamera(const SimCamera&) = delete;
  SimCamera& operator=(const SimCamera&) = delete;

  [[nodiscard]] CameraFormat format() const noexcept override { return params_.format; }
  // Renders the scene as it is now. Real-time safe in the sense of no allocation, lock or I/O,
  // but it takes milliseconds: run it on a camera thread.
  CaptureResult capture(int64_t now_ns, const RgbImageView& out) noexcept override;

  // Controls. Real-time safe.
  void zoomSteps(int steps) noexcept override;
  void panTiltSteps(int pan_steps, int tilt_steps) noexcept override;
  void setPanTilt(double pan_rad, double tilt_rad) noexcept override;
  void setFollowHand(bool on) noexcept override;
  [[nodiscard]] CameraState state() const noexcept override { return state_; }
  // Absolute field of view, clamped to the zoom range. Real-time safe.
  void setHfov(double hfov_rad) noexcept override;
  // Advances the follow-hand motion to now_ns without rendering (capture() does it too).
  // Real-time safe.
  void update(int64_t now_ns) noexcept;

  // Camera pose in the base frame, optical axes as OpenCV's: x right, y down, z forward.
  [[nodiscard]] Pose pose() const noexcept;
  // Pixel coordinates of a base-frame point in the current view (u right, v down; the top-left
  // pixel's centre is (0.5, 0.5)); false when it is behind the camera. Real-time safe.
  [[nodiscard]] bool project(const Vec3& p_base, double& u_px, double& v_px) const noexcept;
  // Pan and tilt that would put p_base on the optical axis, without limits. Real-time safe.
  void aimAt(const Vec3& p_base, double& pan_rad, double& tilt_rad) const noexcept;

  // The arm's joint positions the last capture drew (base frame): base, shoulder, elbow, wrist
  // centre, flange, tool point. Real-time safe.
  [[nodiscard]] const std::array<Vec3, 6>& jointPositions() const noexcept {
    return p_joints_base_;
  }

 private:
  struct Renderer;

  // R_base_cam for the current pan/tilt. Real-time safe.
  [[nodiscard]] Mat3 rotation() const noexcept;
  void clampPanTilt(double& pan_rad, double& tilt_rad) const noexcept;

  const RobotArm& arm_;
  const WorkCell& cell_;
  SimCameraParams params_;
  ArmKinematics kin_;
  CameraState state_;
  double home_azimuth_rad_ = 0.0;
  double home_elevation_rad_ = 0.0;
  int64_t last_update_ns_ = 0;
  bool updated_ = false;
  uint64_t sequence_ = 0;
  std::array<Vec3, 6> p_joints_base_{};
  std::unique_ptr<Renderer> renderer_;
};

}  // namespace tele
