// Camera interface: the slave's pan/tilt/zoom camera, capturing 8-bit RGB frames at a configured
// resolution and rate, and taking the operator's controls (zoom in/out by steps, pan/tilt by
// steps or to absolute angles, follow-hand mode on/off).
//
// Frames go into a plain buffer (RgbImageView), so drivers needs no video library; tele::video's
// RgbFrame gives one with {frame.data(), frame.width(), frame.height(), frame.stride()}. One
// thread owns a camera (captures and applies controls); controls arriving on another thread are
// forwarded to it (a mailbox or ring), never called concurrently.
//
//   tele::RgbImageView view{frame.data(), frame.width(), frame.height(), frame.stride()};
//   tele::CaptureResult r = camera.capture(tele::nowNs(), view);
//   camera.zoomSteps(+1);           // zoom in one step
//   camera.panTiltSteps(-2, 0);     // pan two steps to the right
//   tele::CameraState s = camera.state();
#pragma once

#include <cstdint>

namespace tele {

// A caller-owned RGB image: width x height pixels of 3 bytes (R, G, B), rows stride_bytes apart.
struct RgbImageView {
  uint8_t* data = nullptr;
  int width = 0;
  int height = 0;
  int stride_bytes = 0;
};

struct CameraFormat {
  int width = 1280;
  int height = 720;
  double rate_hz = 30.0;  // frames per second the camera is meant to be read at
};

// Pan and tilt are measured from the camera's home direction (its mount's look-at point):
// pan > 0 turns the view to the left (counter-clockwise about the base z axis), tilt > 0 up.
struct CameraState {
  double pan_rad = 0.0;
  double tilt_rad = 0.0;
  double hfov_rad = 0.0;  // horizontal field of view: smaller is zoomed in
  bool follow_hand = false;
};

struct CaptureResult {
  bool ok = false;         // false: the buffer does not match the format (nothing written)
  int64_t capture_ns = 0;  // when the image was sensed (CLOCK_MONOTONIC ns)
  uint64_t sequence = 0;   // frame counter, from 1
};

class Camera {
 public:
  virtual ~Camera() = default;

  virtual void open() {}
  virtual void close() {}
  [[nodiscard]] virtual CameraFormat format() const noexcept = 0;
  // Captures the frame at `now_ns` into `out`, whose width and height must equal format()'s
  // (stride at least width * 3). Also advances the follow-hand motion to now_ns.
  virtual CaptureResult capture(int64_t now_ns, const RgbImageView& out) noexcept = 0;

  // Zooms in (steps > 0) or out (steps < 0), within the camera's field-of-view range.
  virtual void zoomSteps(int steps) noexcept = 0;
  // Pans (> 0: left) and tilts (> 0: up) by whole steps, within the limits; ends follow-hand.
  virtual void panTiltSteps(int pan_steps, int tilt_steps) noexcept = 0;
  // Turns to absolute angles from the home direction, within the limits; ends follow-hand.
  virtual void setPanTilt(double pan_rad, double tilt_rad) noexcept = 0;
  // Absolute horizontal field of view, clamped to the zoom range.
  virtual void setHfov(double hfov_rad) noexcept = 0;
  // Follow-hand: pan and tilt track the hand (rate-limited) to keep it near the image centre.
  virtual void setFollowHand(bool on) noexcept = 0;
  [[nodiscard]] virtual CameraState state() const noexcept = 0;
};

}  // namespace tele
