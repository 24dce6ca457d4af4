// The wire protocol's bytes, pinned: one message of every type, every field set to a value of
// its own (flags and enums off their defaults), encoded by the version-1 encoder as it was before
// the codec became table-driven, in tests/net/golden/wire_v1.txt. Any codec must produce exactly
// those bytes and decode them back to the same message.
//
// To record the file again (only when the protocol's version changes):
//   TELE_WIRE_GOLDEN_WRITE=tests/net/golden/wire_v1.txt build/tests/test_net -tc='*golden*'
#include <doctest/doctest.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;

namespace {

Pose pose(double x, double y, double z, double angle, const Vec3& axis) {
  Pose X;
  X.p = Vec3(x, y, z);
  X.q = Quat(Eigen::AngleAxisd(angle, axis.normalized()));
  return X;
}

const std::vector<uint8_t>& fragmentBytes() {
  static const std::vector<uint8_t> d = [] {
    std::vector<uint8_t> v(97);
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<uint8_t>(255 - i * 3);
    return v;
  }();
  return d;
}

// name -> (header, payload), one per message type (the camera control once per op).
std::vector<std::pair<std::string, Message>> samples() {
  std::vector<std::pair<std::string, Message>> s;
  uint32_t seq = 0x01020304;
  const auto add = [&](const char* name, const Payload& p) {
    Message m;
    m.header = Header{typeOf(p), seq++, -1'234'567'890'123LL + seq};
    m.payload = p;
    s.emplace_back(name, m);
  };
  add("command", CommandMsg{pose(0.4, -0.1, 0.2, 0.3, Vec3(1, 2, 3)),
                            kButtonClutch | kButtonGripper, kCommandReportResult});
  FtSampleMsg ft;
  ft.sample_index = 0x0102030405060708ULL;
  ft.sensed_ns = -42;
  ft.w_sensor.force_N = Vec3(1.5, -2.25, 9.75);
  ft.w_sensor.torque_Nm = Vec3(0.01, 0.02, -0.03);
  ft.R_base_sensor = Quat(Eigen::AngleAxisd(3.0, Vec3::UnitX()));
  ft.contact = true;
  add("ft_sample", ft);
  add("heartbeat",
      HeartbeatMsg{Role::kSlave, 0xA1B2C3D4, pose(-0.3, 0.25, 0.7, 1.1, Vec3(0, 1, 1))});
  add("clock_ping", ClockPingMsg{0xDEADBEEF, 987'654'321'012LL});
  add("clock_pong",
      ClockPongMsg{0xCAFEF00D, 987'654'321'012LL, -5'000'000'001LL, -4'999'000'000LL});
  add("estop", EStopMsg{EStopAction::kClear, 0x11223344});
  SafetyStateMsg ss;
  ss.estop_engaged = true;
  ss.last_stop = SafetyStop::kJointSpeed;
  ss.last_estop_id = 77;
  ss.stops = 0xFFFFFFFE;
  ss.refused = 12345;
  ss.resume_guard = true;
  add("safety_state", ss);
  VideoFragmentMsg v;
  v.frame_id = 0x00ABCDEF;
  v.fragment_index = 3;
  v.fragment_count = 9;
  v.capture_ns = 1'000'000'000'007LL;
  v.frame_bytes = 9 * 1376;
  v.offset = 3 * 1376;
  v.width = 1280;
  v.height = 720;
  v.quality = 95;
  v.data = fragmentBytes();
  add("video_fragment", v);
  CameraControlMsg zoom;
  zoom.op = CameraOp::kZoomSteps;
  zoom.zoom_steps = -37;
  zoom.control_id = 901;
  add("camera_control_zoom_steps", zoom);
  CameraControlMsg steps;
  steps.op = CameraOp::kPanTiltSteps;
  steps.pan_steps = 250;
  steps.tilt_steps = -999;
  steps.control_id = 902;
  add("camera_control_pan_tilt_steps", steps);
  CameraControlMsg set;
  set.op = CameraOp::kSetPanTilt;
  set.pan_rad = -2.5;
  set.tilt_rad = 1.25;
  set.control_id = 903;
  add("camera_control_set_pan_tilt", set);
  CameraControlMsg follow;
  follow.op = CameraOp::kFollowHand;
  follow.on = true;
  follow.control_id = 904;
  add("camera_control_follow_hand", follow);
  CameraControlMsg fov;
  fov.op = CameraOp::kSetZoom;
  fov.hfov_rad = 0.75;
  fov.control_id = 905;
  add("camera_control_set_zoom", fov);
  CameraStateMsg cs;
  cs.pan_rad = 0.5;
  cs.tilt_rad = -0.25;
  cs.hfov_rad = 1.0;
  cs.follow_hand = true;
  cs.last_control_id = 905;
  cs.width = 1920;
  cs.height = 1080;
  cs.fps = 29.97f;
  cs.quality = 90;
  cs.frames_sent = 0x80000001;
  add("camera_state", cs);
  MotionReportMsg mr;
  mr.event = MotionEvent::kStopped;
  mr.motion_id = 41;
  mr.command_seq = 0x10203040;
  mr.replans = 6;
  mr.command_sent_ns = 111'111'111'111LL;
  mr.command_received_ns = -222'222'222'222LL;
  mr.motion_start_ns = -222'222'000'000LL;
  mr.segment_start_ns = -222'221'000'000LL;
  mr.event_ns = -222'220'000'000LL;
  mr.X_start = pose(0.5, 0.0, 0.3, 0.1, Vec3(0, 0, 1));
  mr.X_final = pose(0.45, 0.05, 0.28, -0.2, Vec3(1, 0, 1));
  mr.p_segment_start = Vec3(0.47, 0.02, 0.29);
  mr.L_mm = 53.25;
  add("motion_report", mr);
  ArmStateMsg as;
  as.sampled_ns = 5'555'555'555LL;
  as.X_base_hand = pose(0.6, -0.2, 0.1, 2.0, Vec3(1, 1, 0));
  as.q << 0.1, -0.2, 0.3, -1.4, 2.5, -3.6;
  as.motion_id = 42;
  as.moving = true;
  add("arm_state", as);
  add("energy", EnergyMsg{0xA1A2A3A4u, true, 1.5, 0.25, -12});
  ModelUpdateMsg mu;
  mu.estimate_seq = 77;
  mu.episodes = 3;
  mu.in_contact = true;
  mu.touched = true;
  mu.normal = Vec3(0.6, 0.0, 0.8);
  mu.point = Vec3(0.4, 0.1, 0.0125);
  mu.stiffness_N_per_m = 2667.0;
  mu.damping_Ns_per_m = 30.5;
  mu.confidence = 0.875;
  mu.force_N = 1.25;
  mu.sensed_ns = 9'876'543'210LL;
  add("model_update", mu);
  return s;
}

std::string hex(std::span<const uint8_t> b) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  for (const uint8_t c : b) {
    s += digits[c >> 4];
    s += digits[c & 15];
  }
  return s;
}

std::vector<uint8_t> unhex(const std::string& s) {
  std::vector<uint8_t> b;
  for (size_t i = 0; i + 1 < s.size(); i += 2) {
    b.push_back(static_cast<uint8_t>(std::stoi(s.substr(i, 2), nullptr, 16)));
  }
  return b;
}

std::vector<uint8_t> encoded(const Message& m) {
  std::vector<uint8_t> buf(kMaxDatagram);
  const size_t n = encode(m.header, m.payload, buf);
  REQUIRE(n > 0);
  buf.resize(n);
  return buf;
}

// The fixture file: one "name hex" line per message, '#' lines are comments.
std::map<std::string, std::string> readGolden() {
  std::ifstream in(TELE_WIRE_GOLDEN);
  REQUIRE_MESSAGE(in, "cannot read " TELE_WIRE_GOLDEN);
  std::map<std::string, std::string> g;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string name, bytes;
    ls >> name >> bytes;
    g[name] = bytes;
  }
  return g;
}

}  // namespace

TEST_CASE("golden wire bytes: every message type encodes to the recorded bytes and back") {
  const auto all = samples();
  if (const char* path = std::getenv("TELE_WIRE_GOLDEN_WRITE")) {
    std::ofstream out(path);
    out << "# tele wire protocol version 1: one datagram per line (plain, before sealing), hex.\n"
        << "# Written by tests/net/test_wire_golden.cpp from the encoder of 4449510.\n";
    for (const auto& [name, m] : all) out << name << ' ' << hex(encoded(m)) << '\n';
    REQUIRE(out.good());
    MESSAGE("wrote " << path);
    return;
  }
  const auto golden = readGolden();
  CHECK(golden.size() == all.size());
  for (const auto& [name, m] : all) {
    CAPTURE(name);
    const auto it = golden.find(name);
    REQUIRE(it != golden.end());
    const std::vector<uint8_t> bytes = encoded(m);
    CHECK(hex(bytes) == it->second);
    // The recorded bytes decode, and encode again to themselves.
    const std::vector<uint8_t> recorded = unhex(it->second);
    Message back;
    REQUIRE(decode(recorded, back) == DecodeError::kOk);
    CHECK(back.header.type == m.header.type);
    CHECK(back.header.seq == m.header.seq);
    CHECK(back.header.sender_ns == m.header.sender_ns);
    CHECK(back.payload.index() == m.payload.index());
    CHECK(hex(encoded(back)) == it->second);
  }
}
