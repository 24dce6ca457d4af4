#include "tele/engine/camera_command.hpp"

#include <charconv>
#include <cmath>
#include <vector>

namespace tele {

namespace {

std::vector<std::string_view> words(std::string_view s) {
  std::vector<std::string_view> w;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    const size_t start = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t' && s[i] != '\r') ++i;
    if (i > start) w.push_back(s.substr(start, i - start));
  }
  return w;
}

bool toDouble(std::string_view w, double& v) {
  if (!w.empty() && w.front() == '+') w.remove_prefix(1);
  const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
  return r.ec == std::errc() && r.ptr == w.data() + w.size() && std::isfinite(v);
}

bool toSteps(std::string_view w, int limit, int16_t& v) {
  double d = 0;
  if (!toDouble(w, d) || d != std::floor(d) || std::abs(d) > limit) return false;
  v = static_cast<int16_t>(d);
  return true;
}

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

}  // namespace

std::string parseCameraCommand(std::string_view line, net::CameraControlMsg& out) {
  const std::vector<std::string_view> w = words(line);
  if (w.empty()) return "empty camera command";
  const std::string verb(w[0]);
  auto args = [&](size_t n) { return w.size() == n + 1; };
  net::CameraControlMsg c;
  if (verb == "zoom" && args(1)) {
    c.op = net::CameraOp::kZoomSteps;
    if (!toSteps(w[1], net::kMaxCameraZoomSteps, c.zoom_steps)) {
      return "zoom takes whole steps within +-" + std::to_string(net::kMaxCameraZoomSteps);
    }
  } else if ((verb == "pan" || verb == "tilt") && args(1)) {
    c.op = net::CameraOp::kPanTiltSteps;
    int16_t& steps = verb == "pan" ? c.pan_steps : c.tilt_steps;
    if (!toSteps(w[1], net::kMaxCameraPanTiltSteps, steps)) {
      return verb + " takes whole steps within +-" + std::to_string(net::kMaxCameraPanTiltSteps);
    }
  } else if (verb == "fov" && args(1)) {
    c.op = net::CameraOp::kSetZoom;
    double deg = 0;
    if (!toDouble(w[1], deg) || deg <= 0 || deg >= 180) return "fov takes degrees in (0, 180)";
    c.hfov_rad = deg * kDegToRad;
  } else if (verb == "look" && args(2)) {
    c.op = net::CameraOp::kSetPanTilt;
    double pan = 0, tilt = 0;
    if (!toDouble(w[1], pan) || !toDouble(w[2], tilt) || std::abs(pan) > 180 ||
        std::abs(tilt) > 90) {
      return "look takes pan within +-180 and tilt within +-90 degrees";
    }
    c.pan_rad = pan * kDegToRad;
    c.tilt_rad = tilt * kDegToRad;
  } else if (verb == "home" && args(0)) {
    c.op = net::CameraOp::kSetPanTilt;
  } else if (verb == "follow" && args(1) && (w[1] == "on" || w[1] == "off")) {
    c.op = net::CameraOp::kFollowHand;
    c.on = w[1] == "on";
  } else {
    return "unknown camera command '" + std::string(line) +
           "' (zoom N, fov DEG, pan N, tilt N, look PAN TILT, home, follow on|off)";
  }
  out = c;
  return "";
}

}  // namespace tele
