// The operator's window (the paper's Figure 6): the newest camera frame, the VR arm in the work
// cell in 3D, the joint angles lower left, the camera buttons lower middle, and the indicators
// and live plots lower right. GLFW + OpenGL 3.3 core + Dear ImGui.
//
// Threads: the window lives on the thread that creates it, which must be the process's main
// thread (GLFW polls events there) and must call frame() in a loop. It never makes an engine
// thread wait: it takes the newest frame from the render stage's exchange and reads the engine's
// mailboxes (MasterEngine::display()). Its input reaches the engine the same way: the pointer
// stylus's mailbox for the hand, MasterEngine::sendCameraControl() for the camera.
//
// Controls with the pointer stylus (master.device = "pointer"), in the 3D view:
//   left drag           moves the hand in the view plane
//   shift + left drag   moves it in depth (towards / away from the viewer); so does the wheel
//   right drag          orbits the view; ctrl + wheel zooms it
//   space (held)        clutch: the stylus moves, the arm stays (re-indexing)
//   G                   toggles the gripper
// With either device: E (or the red E-STOP button, status panel) engages the slave's latched
// e-stop, shift+E (or Clear e-stop) clears it; the panel shows its state as the slave reports it.
//
//   tele::gui::OperatorWindow w(engine, profile, &stylus, {});
//   while (w.frame()) { if (status_due) w.setStatus(engine.status()); }
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/drivers/pointer_stylus.hpp"
#include "tele/engine/master_engine.hpp"

namespace tele::gui {

struct WindowOptions {
  int width = 1920;
  int height = 1080;
  double fps = 60.0;  // frame pacing; 0: as fast as it can draw
  std::string title = "tele master";
};

// A rectangle in window pixels, origin top left.
struct Rect {
  int x = 0;
  int y = 0;
  int w = 0;
  int h = 0;
  [[nodiscard]] bool contains(double px, double py) const noexcept {
    return px >= x && py >= y && px < x + w && py < y + h;
  }
};

// Where everything goes in a window of width x height showing video_w x video_h frames: the
// video top left (shown at 1:1 when its area is large enough, else scaled down to fit, centred),
// the 3D view top right, and the bottom strip split into joints, camera and status panels.
struct WindowLayout {
  Rect video_area;
  Rect video;  // the frame itself, within video_area
  Rect scene;
  Rect joints;
  Rect camera;
  Rect status;
};
[[nodiscard]] WindowLayout computeLayout(int width, int height, int video_w, int video_h) noexcept;

class OperatorWindow {
 public:
  // Opens the window on the X display in DISPLAY (an OpenGL 3.3 core context, Dear ImGui).
  // `engine` must outlive it and have had enableDisplay() called; `stylus` (null: the hand is
  // scripted) is driven by the mouse and keyboard. Throws tele::Error when the engine's display
  // is not enabled, or there is no display or no OpenGL 3.3 context.
  OperatorWindow(MasterEngine& engine, const Profile& profile, PointerStylus* stylus,
                 const WindowOptions& options);
  ~OperatorWindow();
  OperatorWindow(const OperatorWindow&) = delete;
  OperatorWindow& operator=(const OperatorWindow&) = delete;

  // One frame: events, the newest camera frame, the scene, the panels, present, then wait for
  // the next frame's time. False once the window has been asked to close.
  bool frame();
  // The engine's status for the indicators; the caller polls MasterEngine::status() (which has
  // one caller) at its own pace.
  void setStatus(const MasterStatus& status);

  // Writes the next frame presented at `path` (writeImage()): screenshotWritten() once done, or
  // screenshotError() saying why it could not be (the session goes on either way).
  void requestScreenshot(const std::string& path);
  [[nodiscard]] bool screenshotWritten() const noexcept { return screenshot_written_; }
  [[nodiscard]] const std::string& screenshotError() const noexcept { return screenshot_error_; }
  // Keeps the next frame's pixels (RGB, rows top down, width * height * 3) in capture().
  void requestCapture() noexcept { capture_requested_ = true; }
  [[nodiscard]] const std::vector<uint8_t>& capture() const noexcept { return capture_; }

  [[nodiscard]] const WindowLayout& layout() const noexcept { return layout_; }
  // The window's position on the screen, and where the last frame drew the camera or e-stop
  // button `label` ("E-STOP", "Clear e-stop"; empty when it did not), for synthetic input.
  void screenPosition(int& x, int& y) const;
  [[nodiscard]] Rect buttonRect(const std::string& label) const;
  // The camera frame the last frame() showed (null before the first), unchanged until the next.
  [[nodiscard]] const video::RgbFrame* shownFrame() const noexcept { return shown_; }
  // The VR arm's joint angles (deg) the readout showed last.
  [[nodiscard]] JointVector shownJointsDeg() const noexcept;

  // Frames, frame rate, frame time, camera frames shown and their capture-to-screen latency.
  [[nodiscard]] nlohmann::json metrics() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  WindowLayout layout_;
  const video::RgbFrame* shown_ = nullptr;
  bool capture_requested_ = false;
  std::vector<uint8_t> capture_;
  bool screenshot_written_ = false;
  std::string screenshot_error_;
};

// Writes RGB pixels (rows top down) as a PNG, or as a JPEG (quality 90) when `path` ends in
// .jpg or .jpeg. Throws tele::Error when it cannot.
void writeImage(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb);

}  // namespace tele::gui
