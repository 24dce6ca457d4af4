#include <doctest/doctest.h>

#include "tele/engine/camera_command.hpp"

TEST_CASE("camera commands parse into control messages, bad ones name the problem") {
  tele::net::CameraControlMsg c;
  CHECK(tele::parseCameraCommand("zoom +2", c).empty());
  CHECK(c.op == tele::net::CameraOp::kZoomSteps);
  CHECK(c.zoom_steps == 2);
  CHECK(tele::parseCameraCommand("  pan -3 ", c).empty());
  CHECK(c.op == tele::net::CameraOp::kPanTiltSteps);
  CHECK(c.pan_steps == -3);
  CHECK(c.tilt_steps == 0);
  CHECK(tele::parseCameraCommand("tilt 4", c).empty());
  CHECK(c.tilt_steps == 4);
  CHECK(tele::parseCameraCommand("look 10 -5", c).empty());
  CHECK(c.op == tele::net::CameraOp::kSetPanTilt);
  CHECK(c.pan_rad == doctest::Approx(10 * 3.14159265358979 / 180));
  CHECK(c.tilt_rad == doctest::Approx(-5 * 3.14159265358979 / 180));
  CHECK(tele::parseCameraCommand("fov 40", c).empty());
  CHECK(c.op == tele::net::CameraOp::kSetZoom);
  CHECK(tele::parseCameraCommand("follow off", c).empty());
  CHECK(c.op == tele::net::CameraOp::kFollowHand);
  CHECK_FALSE(c.on);
  CHECK(tele::parseCameraCommand("home", c).empty());
  CHECK(c.pan_rad == 0.0);
  for (const char* bad : {"", "zoom", "zoom 1.5", "zoom 101", "pan x", "look 1", "look 200 0",
                          "fov 0", "fov nan", "follow maybe", "dance 3", "zoom 1 2"}) {
    CAPTURE(bad);
    CHECK_FALSE(tele::parseCameraCommand(bad, c).empty());
  }
}
