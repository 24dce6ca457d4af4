// The operator window on a real X display (Xvfb, under xvfb-run) with both engines in this
// process: the pixels it presents, its joint readout, and its camera buttons and pointer drags
// reaching the slave through the same paths a person's clicks take (synthetic X events, XTest).
#include <doctest/doctest.h>
#include <stb_image.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/gui/operator_window.hpp"
#include "tele/sim/sim_setup.hpp"
#include "test_keys.hpp"
#include "x_input.hpp"

using namespace tele;

namespace {

// How long a wait for the window, the engines and the camera may take: only a bound on a hung
// test. Under a sanitizer with other tests running, llvmpipe may draw only a few window frames a
// second, and the engines' status reaches the window every 10th of them.
constexpr double kWaitS = 60.0;

// The window's region `r` of a capture (RGB, rows top down, `width` pixels wide).
video::RgbFrame crop(const std::vector<uint8_t>& rgb, int width, const gui::Rect& r) {
  REQUIRE(rgb.size() >= static_cast<size_t>((r.y + r.h) * width) * 3);
  REQUIRE(r.x + r.w <= width);
  video::RgbFrame out(r.w, r.h);
  for (int y = 0; y < r.h; ++y) {
    std::copy_n(rgb.data() + (static_cast<size_t>(r.y + y) * width + r.x) * 3,
                static_cast<size_t>(r.w) * 3, out.row(y));
  }
  return out;
}

// Master (pointer stylus) and slave in this process, the window on the master.
struct GuiSession {
  explicit GuiSession(std::vector<std::string> extra) {
    std::vector<std::string> sets = {
        "link.enabled=false",     "net.slave_control_port=0",
        "net.slave_video_port=0", "realtime.lock_memory=false",
        "video.fps=30",           "video.follow_hand=false",
        "master.device=pointer",  "security.key_dir=" + test::keyDir()};
    sets.insert(sets.end(), extra.begin(), extra.end());
    profile = loadProfile("default", sets);
    slave_dev = std::make_unique<SimSlaveDevices>(profile);
    slave = std::make_unique<SlaveEngine>(profile, slave_dev->mirrored, slave_dev->fts,
                                          &slave_dev->camera);
    slave->start();
    profile.net.slave_control_port = slave->controlPort();
    profile.net.slave_video_port = slave->videoPort();
    master = std::make_unique<MasterEngine>(profile, stylus);
    master->enableDisplay();
    window = std::make_unique<gui::OperatorWindow>(*master, profile, &stylus,
                                                   gui::WindowOptions{1920, 1080, 60.0, "test"});
    master->start();
  }
  ~GuiSession() {
    window.reset();
    master->stop();
    slave->stop();
  }

  // Runs window frames (with the engine's status every 10th) until `done` or `timeout_s`.
  bool frames(const std::function<bool()>& done, double timeout_s) {
    const int64_t end = nowNs() + sToNs(timeout_s);
    int n = 0;
    while (nowNs() < end) {
      if (n++ % 10 == 0) {
        status = master->status();
        window->setStatus(status);
      }
      REQUIRE(window->frame());
      if (done()) return true;
    }
    return false;
  }
  void frames(int n) {
    int i = 0;
    (void)frames([&] { return ++i >= n; }, 30.0);
  }
  // The pixels of the next frame.
  const std::vector<uint8_t>& capture() {
    window->requestCapture();
    frames(1);
    return window->capture();
  }

  // Synthetic pointer input at window coordinates, through the X server.
  void pointerTo(int x, int y) {
    int wx = 0;
    int wy = 0;
    window->screenPosition(wx, wy);
    x11.moveTo(wx + x, wy + y);
    frames(3);
  }
  void button(bool down) {
    x11.leftButton(down);
    frames(3);
  }

  Profile profile;
  PointerStylus stylus;
  std::unique_ptr<SimSlaveDevices> slave_dev;
  std::unique_ptr<SlaveEngine> slave;
  std::unique_ptr<MasterEngine> master;
  std::unique_ptr<gui::OperatorWindow> window;
  MasterStatus status;
  test::XInput x11;
};

}  // namespace

TEST_CASE("the operator window shows the decoded frames, follows the arm and drives the camera") {
  GuiSession s({});
  const gui::WindowLayout& l = s.window->layout();
  REQUIRE(l.video.w == 1280);
  REQUIRE(l.video.h == 720);

  // A camera frame shown, the camera's state in, and the arm at rest (the stylus untouched):
  // two consecutive camera frames differ by the sensor noise only.
  REQUIRE(s.frames([&] { return s.window->shownFrame() && s.status.camera_valid; }, kWaitS));
  video::RgbFrame previous(1280, 720);
  uint64_t previous_seq = 0;
  double still_psnr = 0.0;
  REQUIRE(s.frames(
      [&] {
        const video::RgbFrame* f = s.window->shownFrame();
        if (f->sequence() == previous_seq) return false;
        still_psnr = previous_seq ? video::psnrDb(*f, previous) : 0.0;
        (void)previous.setSize(f->width(), f->height());
        std::copy_n(f->data(), f->sizeBytes(), previous.data());
        previous_seq = f->sequence();
        return still_psnr > 33.0;
      },
      kWaitS));
  MESSAGE("consecutive frames of the arm at rest: PSNR " << still_psnr << " dB");

  SUBCASE("the video region is the decoded camera frame, pixel for pixel") {
    const std::vector<uint8_t>& px = s.capture();
    const video::RgbFrame* shown = s.window->shownFrame();
    REQUIRE(shown != nullptr);
    const video::RgbFrame region = crop(px, 1920, l.video);
    CHECK(std::isinf(video::psnrDb(region, *shown)));  // identical
    // And it is a camera image, not a blank: its pixels vary.
    int lo = 255;
    int hi = 0;
    for (uint8_t b : shown->bytes()) {
      lo = std::min<int>(lo, b);
      hi = std::max<int>(hi, b);
    }
    CHECK(hi - lo > 100);
  }

  SUBCASE("a click on Zoom in changes the slave's camera, and then the image") {
    const gui::Rect b = s.window->buttonRect("Zoom in");
    REQUIRE(b.w > 0);
    const double hfov0 = s.status.camera.hfov_rad;
    const uint64_t seq0 = previous_seq;
    s.pointerTo(b.x + b.w / 2, b.y + b.h / 2);
    s.button(true);
    s.button(false);
    // The slave applied it: its camera reports the narrower view and the control's id.
    REQUIRE(s.frames(
        [&] { return s.status.camera.last_control_id == 1 && s.status.camera.hfov_rad < hfov0; },
        kWaitS));
    // Then a frame captured with the new zoom reaches the window, and it is another image.
    double zoomed_psnr = 100.0;
    REQUIRE(s.frames(
        [&] {
          const video::RgbFrame* f = s.window->shownFrame();
          if (f->sequence() < seq0 + 3) return false;
          zoomed_psnr = video::psnrDb(*f, previous);
          return zoomed_psnr < still_psnr - 8.0;
        },
        kWaitS));
    MESSAGE("zoomed frame against the frame before the click: PSNR " << zoomed_psnr << " dB");
    const std::vector<uint8_t>& px = s.capture();
    CHECK(std::isinf(video::psnrDb(crop(px, 1920, l.video), *s.window->shownFrame())));
    CHECK(s.window->metrics()["camera_clicks"] == 1);
    // On the slave's side, once stopped: one control applied, the camera zoomed in.
    s.master->stop();
    s.slave->stop();
    const auto sv = s.slave->metrics()["video"];
    CHECK(sv["controls_applied"] == 1);
    CHECK(sv["camera"]["hfov_rad"].get<double>() < hfov0);
    CHECK(sv["camera"]["last_control_id"] == 1);
  }

  SUBCASE("a drag in the 3D view moves the arm, and the joint readout changes") {
    const JointVector q0 = s.window->shownJointsDeg();
    const video::RgbFrame readout0 = crop(s.capture(), 1920, l.joints);
    net::ArmStateMsg real0;
    REQUIRE(s.master->display().arm_state.read(real0));
    // Drag 120 px to the right through the middle of the 3D view: 6 cm of hand travel.
    const int cx = l.scene.x + l.scene.w / 2;
    const int cy = l.scene.y + l.scene.h / 2;
    s.pointerTo(cx, cy);
    s.button(true);
    for (int dx = 10; dx <= 120; dx += 10) s.pointerTo(cx + dx, cy);
    s.button(false);
    CHECK(s.stylus.state().X_device_stylus.p.norm() > 0.01);  // 6 cm / position scale 3
    // The VR arm follows (predictive display), the real arm too; the readout with them.
    REQUIRE(s.frames([&] { return (s.window->shownJointsDeg() - q0).cwiseAbs().maxCoeff() > 2.0; },
                     kWaitS));
    const video::RgbFrame readout1 = crop(s.capture(), 1920, l.joints);
    CHECK(video::psnrDb(readout1, readout0) < 40.0);  // the digits changed
    net::ArmStateMsg real1;
    REQUIRE(s.frames(
        [&] {
          return s.master->display().arm_state.read(real1) &&
                 (real1.X_base_hand.p - real0.X_base_hand.p).norm() > 0.03;
        },
        kWaitS));
  }
}

TEST_CASE("the E-STOP button and the E key engage the slave's e-stop; Clear and shift+E clear it") {
  GuiSession s({"video.enabled=false"});
  REQUIRE(s.frames([&] { return s.status.safety_valid && s.status.link_state == LinkState::kUp; },
                   kWaitS));
  CHECK_FALSE(s.status.estop_engaged);
  auto click = [&](const char* label) {
    const gui::Rect b = s.window->buttonRect(label);
    REQUIRE(b.w > 0);
    s.pointerTo(b.x + b.w / 2, b.y + b.h / 2);
    s.button(true);
    s.button(false);
  };
  auto engaged = [&](bool want) {
    return s.frames(
        [&] { return s.status.estop_engaged == want && s.slave->status().estop_engaged == want; },
        kWaitS);
  };
  click("E-STOP");
  REQUIRE(engaged(true));
  CHECK(s.status.slave_last_stop == "estop");
  click("Clear e-stop");
  REQUIRE(engaged(false));
  // The keys, with the pointer away from any button.
  s.pointerTo(s.window->layout().scene.x + 40, s.window->layout().scene.y + 40);
  s.x11.key("e", true);
  s.frames(2);
  s.x11.key("e", false);
  REQUIRE(engaged(true));
  s.x11.key("Shift_L", true);
  s.x11.key("e", true);
  s.frames(2);
  s.x11.key("e", false);
  s.x11.key("Shift_L", false);
  REQUIRE(engaged(false));
  const auto wm = s.window->metrics();
  CHECK(wm["estop_engage_requests"] == 2);
  CHECK(wm["estop_clear_requests"] == 2);
  s.master->stop();
  s.slave->stop();
  CHECK(s.slave->metrics()["safety"]["estop_engagements"] == 2);
  CHECK(s.slave->metrics()["safety"]["estop_clears"] == 2);
}

TEST_CASE("screenshots are written as PNG, or JPEG for .jpg, and bad ones say why") {
  constexpr int kW = 64;
  constexpr int kH = 32;
  std::vector<uint8_t> rgb(kW * kH * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<uint8_t>((i / 3 % kW) * 4);
  const std::string dir = std::filesystem::temp_directory_path() / "tele_test_write_image";
  std::filesystem::create_directories(dir);
  for (const char* name : {"a.png", "a.jpg"}) {
    CAPTURE(name);
    const std::string path = dir + "/" + name;
    gui::writeImage(path, kW, kH, rgb);
    int w = 0;
    int h = 0;
    int n = 0;
    unsigned char* back = stbi_load(path.c_str(), &w, &h, &n, 3);
    REQUIRE(back != nullptr);
    CHECK(w == kW);
    CHECK(h == kH);
    int worst = 0;
    for (size_t i = 0; i < rgb.size(); ++i) worst = std::max(worst, std::abs(back[i] - rgb[i]));
    stbi_image_free(back);
    // PNG is lossless; the JPEG of a smooth ramp stays within a few levels.
    CHECK(worst <= (std::string(name) == "a.png" ? 0 : 12));
  }
  CHECK_THROWS_AS(gui::writeImage(dir + "/b.png", kW, kH + 1, rgb), Error);
  CHECK_THROWS_AS(gui::writeImage("/dev/null/b.png", kW, kH, rgb), Error);
}
