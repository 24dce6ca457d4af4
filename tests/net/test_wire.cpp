#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;

namespace {

std::vector<uint8_t> encoded(const Payload& p, uint32_t seq = 7, int64_t t = 123456789) {
  std::vector<uint8_t> buf(kMaxDatagram);
  const size_t n = encode(Header{typeOf(p), seq, t}, p, buf);
  REQUIRE(n > 0);
  buf.resize(n);
  return buf;
}

DecodeError decodeBytes(const std::vector<uint8_t>& b) {
  Message m;
  return decode(b, m);
}

CommandMsg sampleCommand() {
  CommandMsg c;
  c.X_base_hand.p = Vec3(0.4, -0.1, 0.2);
  c.X_base_hand.q = Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  c.buttons = kButtonClutch | kButtonGripper;
  return c;
}

FtSampleMsg sampleFt() {
  FtSampleMsg f;
  f.sample_index = 0x0102030405060708ULL;
  f.sensed_ns = -42;
  f.w_sensor.force_N = Vec3(1.5, -2.25, 9.75);
  f.w_sensor.torque_Nm = Vec3(0.01, 0.02, -0.03);
  f.R_base_sensor = Quat(Eigen::AngleAxisd(3.0, Vec3::UnitX()));
  f.contact = true;
  return f;
}

const std::vector<uint8_t>& sampleVideoData() {
  static const std::vector<uint8_t> data = [] {
    std::vector<uint8_t> d(300);
    for (size_t i = 0; i < d.size(); ++i) d[i] = static_cast<uint8_t>(i * 7 + 3);
    return d;
  }();
  return data;
}

VideoFragmentMsg sampleVideo() {
  VideoFragmentMsg v;
  v.frame_id = 0xCAFEF00Du;
  v.fragment_index = 2;
  v.fragment_count = 5;
  v.capture_ns = -1'000'000'007;
  v.frame_bytes = 1300;
  v.offset = 600;
  v.width = 640;
  v.height = 480;
  v.codec = VideoCodec::kJpeg;
  v.quality = 85;
  v.data = sampleVideoData();
  return v;
}

// Offset of each kVideoFragment field in the datagram.
constexpr size_t kVfFrameId = kHeaderSize + 0;
constexpr size_t kVfIndex = kHeaderSize + 4;
constexpr size_t kVfCount = kHeaderSize + 6;
constexpr size_t kVfFrameBytes = kHeaderSize + 16;
constexpr size_t kVfOffset = kHeaderSize + 20;
constexpr size_t kVfWidth = kHeaderSize + 24;
constexpr size_t kVfHeight = kHeaderSize + 26;
constexpr size_t kVfCodec = kHeaderSize + 28;
constexpr size_t kVfQuality = kHeaderSize + 29;
constexpr size_t kVfReserved = kHeaderSize + 30;

CameraControlMsg zoomControl(int16_t steps, uint32_t id = 0x01020304u) {
  CameraControlMsg c;
  c.op = CameraOp::kZoomSteps;
  c.zoom_steps = steps;
  c.control_id = id;
  return c;
}

CameraControlMsg panTiltStepsControl(int16_t pan, int16_t tilt) {
  CameraControlMsg c;
  c.op = CameraOp::kPanTiltSteps;
  c.pan_steps = pan;
  c.tilt_steps = tilt;
  c.control_id = 11;
  return c;
}

CameraControlMsg setPanTiltControl(double pan_rad, double tilt_rad) {
  CameraControlMsg c;
  c.op = CameraOp::kSetPanTilt;
  c.pan_rad = pan_rad;
  c.tilt_rad = tilt_rad;
  c.control_id = 12;
  return c;
}

CameraControlMsg followControl(bool on) {
  CameraControlMsg c;
  c.op = CameraOp::kFollowHand;
  c.on = on;
  c.control_id = 13;
  return c;
}

CameraControlMsg setZoomControl(double hfov_rad) {
  CameraControlMsg c;
  c.op = CameraOp::kSetZoom;
  c.hfov_rad = hfov_rad;
  c.control_id = 14;
  return c;
}

CameraStateMsg sampleCameraState() {
  CameraStateMsg s;
  s.pan_rad = -0.75;
  s.tilt_rad = 0.25;
  s.hfov_rad = 1.0471975511965976;
  s.follow_hand = true;
  s.last_control_id = 0xA0B0C0D0u;
  s.width = 1280;
  s.height = 720;
  s.fps = 29.97f;
  s.quality = 80;
  s.frames_sent = 0x00FEDCBAu;
  return s;
}

// Offset of each kCameraControl field in the datagram.
constexpr size_t kCcOp = kHeaderSize + 0;
constexpr size_t kCcOn = kHeaderSize + 1;
constexpr size_t kCcZoom = kHeaderSize + 2;
constexpr size_t kCcPan = kHeaderSize + 4;
constexpr size_t kCcTilt = kHeaderSize + 6;
constexpr size_t kCcId = kHeaderSize + 8;
constexpr size_t kCcReserved = kHeaderSize + 12;
constexpr size_t kCcPanRad = kHeaderSize + 16;
constexpr size_t kCcTiltRad = kHeaderSize + 24;
constexpr size_t kCcHfov = kHeaderSize + 32;

// Offset of each kCameraState field in the datagram.
constexpr size_t kCsPan = kHeaderSize + 0;
constexpr size_t kCsTilt = kHeaderSize + 8;
constexpr size_t kCsHfov = kHeaderSize + 16;
constexpr size_t kCsControlId = kHeaderSize + 24;
constexpr size_t kCsFrames = kHeaderSize + 28;
constexpr size_t kCsFps = kHeaderSize + 32;
constexpr size_t kCsWidth = kHeaderSize + 36;
constexpr size_t kCsHeight = kHeaderSize + 38;
constexpr size_t kCsQuality = kHeaderSize + 40;
constexpr size_t kCsFollow = kHeaderSize + 41;
constexpr size_t kCsReserved = kHeaderSize + 42;

MotionReportMsg sampleMotionReport() {
  MotionReportMsg r;
  r.event = MotionEvent::kCompleted;
  r.motion_id = 0x11223344u;
  r.command_seq = 0xFFFFFFF0u;
  r.replans = 3;
  r.command_sent_ns = -5'000'000'001;
  r.command_received_ns = 0x0102030405060708LL;
  r.motion_start_ns = 1'700'000'000'000'000'001;
  r.segment_start_ns = 1'700'000'000'500'000'002;
  r.event_ns = 1'700'000'001'250'000'003;
  r.X_start.p = Vec3(0.4, -0.1, 0.2);
  r.X_start.q = Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  r.X_final.p = Vec3(-0.25, 0.5, 0.125);
  r.X_final.q = Quat(Eigen::AngleAxisd(-2.5, Vec3(0, 1, -1).normalized()));
  r.p_segment_start = Vec3(0.1, 0.2, -0.3);
  r.L_mm = 123.456;
  return r;
}

ArmStateMsg sampleArmState() {
  ArmStateMsg a;
  a.sampled_ns = -987'654'321'012LL;
  a.X_base_hand.p = Vec3(0.3, 0.05, -0.45);
  a.X_base_hand.q = Quat(Eigen::AngleAxisd(1.25, Vec3(3, -1, 2).normalized()));
  a.q << 0.1, -1.5, 2.75, -3.125, 12.5, -0.0625;
  a.motion_id = 0xDEADBEEFu;
  a.moving = true;
  return a;
}

ModelUpdateMsg sampleModelUpdate() {
  ModelUpdateMsg u;
  u.estimate_seq = 0x01020304u;
  u.episodes = 7;
  u.in_contact = true;
  u.touched = true;
  u.normal = Vec3(0.0, 0.6, 0.8);
  u.point = Vec3(0.4, -0.125, 0.0125);
  u.stiffness_N_per_m = 2666.5;
  u.damping_Ns_per_m = 31.25;
  u.confidence = 0.9375;
  u.force_N = 0.75;
  u.sensed_ns = 123'456'789LL;
  return u;
}

// Offset of each kMotionReport field in the datagram.
constexpr size_t kMrEvent = kHeaderSize + 0;
constexpr size_t kMrReserved1 = kHeaderSize + 1;
constexpr size_t kMrMotionId = kHeaderSize + 4;
constexpr size_t kMrCommandSeq = kHeaderSize + 8;
constexpr size_t kMrReplans = kHeaderSize + 12;
constexpr size_t kMrReserved2 = kHeaderSize + 16;
constexpr size_t kMrSentNs = kHeaderSize + 20;
constexpr size_t kMrReceivedNs = kHeaderSize + 28;
constexpr size_t kMrMotionStartNs = kHeaderSize + 36;
constexpr size_t kMrSegmentStartNs = kHeaderSize + 44;
constexpr size_t kMrEventNs = kHeaderSize + 52;
constexpr size_t kMrStart = kHeaderSize + 60;  // pose: p (24 bytes) then q (w, x, y, z)
constexpr size_t kMrFinal = kHeaderSize + 116;
constexpr size_t kMrSegmentP = kHeaderSize + 172;
constexpr size_t kMrLmm = kHeaderSize + 196;

// Offset of each kArmState field in the datagram.
constexpr size_t kAsSampledNs = kHeaderSize + 0;
constexpr size_t kAsPose = kHeaderSize + 8;
constexpr size_t kAsJoints = kHeaderSize + 64;
constexpr size_t kAsMotionId = kHeaderSize + 112;
constexpr size_t kAsMoving = kHeaderSize + 116;
constexpr size_t kAsReserved = kHeaderSize + 117;

// Offset of the command's flags word in the datagram.
constexpr size_t kCmdButtons = kHeaderSize + 56;
constexpr size_t kCmdFlags = kHeaderSize + 60;

void putU16(std::vector<uint8_t>& b, size_t at, uint16_t v) {
  b[at] = static_cast<uint8_t>(v);
  b[at + 1] = static_cast<uint8_t>(v >> 8);
}

void putU32(std::vector<uint8_t>& b, size_t at, uint32_t v) {
  for (size_t i = 0; i < 4; ++i) b[at + i] = static_cast<uint8_t>(v >> (8 * i));
}

void putF32(std::vector<uint8_t>& b, size_t at, float v) {
  putU32(b, at, std::bit_cast<uint32_t>(v));
}

void putF64(std::vector<uint8_t>& b, size_t at, double v) {
  const auto u = std::bit_cast<uint64_t>(v);
  for (size_t i = 0; i < 8; ++i) b[at + i] = static_cast<uint8_t>(u >> (8 * i));
}

uint16_t getU16(const std::vector<uint8_t>& b, size_t at) {
  return static_cast<uint16_t>(b[at] | (b[at + 1] << 8));
}

uint32_t getU32(const std::vector<uint8_t>& b, size_t at) {
  uint32_t v = 0;
  for (size_t i = 0; i < 4; ++i) v |= static_cast<uint32_t>(b[at + i]) << (8 * i);
  return v;
}

uint64_t getU64(const std::vector<uint8_t>& b, size_t at) {
  uint64_t u = 0;
  for (size_t i = 0; i < 8; ++i) u |= static_cast<uint64_t>(b[at + i]) << (8 * i);
  return u;
}

double getF64(const std::vector<uint8_t>& b, size_t at) {
  return std::bit_cast<double>(getU64(b, at));
}

// The pose written at `at`: position then quaternion w, x, y, z.
void checkPoseAt(const std::vector<uint8_t>& b, size_t at, const Pose& X) {
  for (int i = 0; i < 3; ++i) CHECK(getF64(b, at + 8 * static_cast<size_t>(i)) == X.p[i]);
  CHECK(getF64(b, at + 24) == X.q.w());
  CHECK(getF64(b, at + 32) == X.q.x());
  CHECK(getF64(b, at + 40) == X.q.y());
  CHECK(getF64(b, at + 48) == X.q.z());
}

void checkSamePose(const Pose& a, const Pose& b) {
  CHECK(a.p == b.p);
  CHECK(a.q.coeffs() == b.q.coeffs());
}

}  // namespace

TEST_CASE("every message type round-trips exactly") {
  const std::vector<Payload> payloads = {
      sampleCommand(),
      sampleFt(),
      HeartbeatMsg{Role::kSlave, 99, Pose{Vec3(0.1, 0.2, 0.3), Quat::Identity()}},
      ClockPingMsg{5, 1'000'000'000'123},
      ClockPongMsg{5, 1'000'000'000'123, 2'000'000'000'000, 2'000'000'000'050},
      sampleVideo(),
      zoomControl(-3),
      sampleCameraState(),
      sampleMotionReport(),
      sampleArmState(),
      EStopMsg{EStopAction::kClear, 0xCAFEF00Du},
      SafetyStateMsg{true, SafetyStop::kContact, 3, 4, 5},
      EnergyMsg{9, true, 0.25, 0.125, 1'000'000'000'777},
      sampleModelUpdate(),
  };
  for (const auto& p : payloads) {
    const auto b = encoded(p, 0xFFFFFFFEu, -7);
    const auto* video = std::get_if<VideoFragmentMsg>(&p);
    CHECK(b.size() == kHeaderSize + payloadSize(typeOf(p)) + (video ? video->data.size() : 0));
    Message m;
    REQUIRE(decode(b, m) == DecodeError::kOk);
    CHECK(m.header.type == typeOf(p));
    CHECK(m.header.seq == 0xFFFFFFFEu);
    CHECK(m.header.sender_ns == -7);
    CHECK(m.payload.index() == p.index());
  }
  Message m;
  REQUIRE(decode(encoded(sampleCommand()), m) == DecodeError::kOk);
  const auto& c = std::get<CommandMsg>(m.payload);
  CHECK(c.X_base_hand.p == sampleCommand().X_base_hand.p);
  CHECK(c.X_base_hand.q.coeffs() == sampleCommand().X_base_hand.q.coeffs());
  CHECK(c.buttons == (kButtonClutch | kButtonGripper));
  CHECK(c.flags == 0);
  REQUIRE(decode(encoded(sampleFt()), m) == DecodeError::kOk);
  const auto& f = std::get<FtSampleMsg>(m.payload);
  CHECK(f.sample_index == sampleFt().sample_index);
  CHECK(f.sensed_ns == -42);
  CHECK(f.w_sensor.force_N == sampleFt().w_sensor.force_N);
  CHECK(f.w_sensor.torque_Nm == sampleFt().w_sensor.torque_Nm);
  CHECK(f.contact);
}

TEST_CASE("the encoding is little-endian with the documented header layout") {
  const auto b =
      encoded(ClockPingMsg{0x11223344u, 0x0102030405060708LL}, 0xA1B2C3D4u, 0x0807060504030201LL);
  CHECK(b[0] == 'T');
  CHECK(b[1] == 'E');
  CHECK(b[2] == 'L');
  CHECK(b[3] == 'E');
  CHECK(b[4] == kProtocolVersion);
  CHECK(b[5] == static_cast<uint8_t>(MsgType::kClockPing));
  CHECK(b[8] == 0xD4);
  CHECK(b[11] == 0xA1);
  CHECK(b[12] == 16);  // payload length
  CHECK(b[16] == 0x01);
  CHECK(b[23] == 0x08);
  CHECK(b[24] == 0x44);  // ping id, first payload field
}

TEST_CASE("encode refuses a buffer that is too small") {
  std::vector<uint8_t> small(kHeaderSize + 3);
  CHECK(encode(Header{}, sampleFt(), small) == 0);
  // A video fragment needs room for its data too.
  std::vector<uint8_t> fixed_only(kHeaderSize + kVideoFragmentFixedSize + 299);
  CHECK(encode(Header{}, sampleVideo(), fixed_only) == 0);
  fixed_only.push_back(0);
  CHECK(encode(Header{}, sampleVideo(), fixed_only) == fixed_only.size());
}

TEST_CASE("a video fragment carries a variable payload, copied in and viewed out") {
  CHECK(typeOf(sampleVideo()) == MsgType::kVideoFragment);
  CHECK(payloadSize(MsgType::kVideoFragment) == kVideoFragmentFixedSize);
  CHECK(kMaxVideoFragmentData == 1376);

  const auto b = encoded(sampleVideo(), 42, 99);
  REQUIRE(b.size() == kHeaderSize + kVideoFragmentFixedSize + 300);
  CHECK(b[5] == 16);
  CHECK(b[12] == static_cast<uint8_t>((kVideoFragmentFixedSize + 300) & 0xFF));  // payload length
  CHECK(b[13] == static_cast<uint8_t>((kVideoFragmentFixedSize + 300) >> 8));
  CHECK(b[kVfFrameId] == 0x0D);  // little-endian frame id
  CHECK(b[kVfFrameId + 3] == 0xCA);
  CHECK(b[kVfIndex] == 2);
  CHECK(b[kVfCount] == 5);
  CHECK(b[kVfOffset] == (600 & 0xFF));
  CHECK(b[kVfOffset + 1] == (600 >> 8));
  CHECK(b[kVfCodec] == 1);
  CHECK(b[kVfQuality] == 85);
  CHECK(b[kVfReserved] == 0);
  CHECK(b[kVfReserved + 1] == 0);
  CHECK(std::equal(sampleVideoData().begin(), sampleVideoData().end(),
                   b.begin() + static_cast<std::ptrdiff_t>(kHeaderSize + kVideoFragmentFixedSize)));

  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  CHECK(m.header.type == MsgType::kVideoFragment);
  CHECK(m.header.seq == 42);
  CHECK(m.header.sender_ns == 99);
  const auto& v = std::get<VideoFragmentMsg>(m.payload);
  const VideoFragmentMsg s = sampleVideo();
  CHECK(v.frame_id == s.frame_id);
  CHECK(v.fragment_index == s.fragment_index);
  CHECK(v.fragment_count == s.fragment_count);
  CHECK(v.capture_ns == s.capture_ns);
  CHECK(v.frame_bytes == s.frame_bytes);
  CHECK(v.offset == s.offset);
  CHECK(v.width == s.width);
  CHECK(v.height == s.height);
  CHECK(v.codec == VideoCodec::kJpeg);
  CHECK(v.quality == s.quality);
  // No copy: the data views the datagram itself.
  CHECK(v.data.data() == b.data() + kHeaderSize + kVideoFragmentFixedSize);
  CHECK(v.data.size() == 300);

  SUBCASE("no data (an empty frame) and the largest fragment") {
    VideoFragmentMsg e = sampleVideo();
    e.fragment_index = 0;
    e.fragment_count = 1;
    e.frame_bytes = 0;
    e.offset = 0;
    e.data = {};
    const auto eb = encoded(e);
    CHECK(eb.size() == kHeaderSize + kVideoFragmentFixedSize);
    REQUIRE(decode(eb, m) == DecodeError::kOk);
    CHECK(std::get<VideoFragmentMsg>(m.payload).data.empty());

    const std::vector<uint8_t> big(kMaxVideoFragmentData, 0x5A);
    VideoFragmentMsg l = sampleVideo();
    l.frame_bytes = 100'000;
    l.data = big;
    const auto lb = encoded(l);
    CHECK(lb.size() == kMaxDatagram);
    REQUIRE(decode(lb, m) == DecodeError::kOk);
    CHECK(std::get<VideoFragmentMsg>(m.payload).data.size() == kMaxVideoFragmentData);
    // One byte more does not fit a datagram: encode refuses it.
    const std::vector<uint8_t> too_big(kMaxVideoFragmentData + 1, 0x5A);
    l.data = too_big;
    std::vector<uint8_t> buf(4 * kMaxDatagram);
    CHECK(encode(Header{}, l, buf) == 0);
  }
}

TEST_CASE("malformed video fragments are rejected with their reasons") {
  const auto good = encoded(sampleVideo());
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("payload shorter than the fixed part") {
    // A 16-byte payload (a ping's) labelled as a video fragment, lengths consistent.
    auto b = encoded(ClockPingMsg{1, 2});
    b[5] = static_cast<uint8_t>(MsgType::kVideoFragment);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    std::vector<uint8_t> header_only(good.begin(), good.begin() + kHeaderSize);
    header_only[12] = 0;
    header_only[13] = 0;
    CHECK(decodeBytes(header_only) == DecodeError::kBadPayloadSize);
  }
  SUBCASE("length field against datagram size") {
    auto b = good;
    b.pop_back();
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
    b = good;
    b.push_back(1);
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
  SUBCASE("fragment index and count") {
    auto b = good;
    putU16(b, kVfIndex, 5);  // == count
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    putU16(b, kVfIndex, 0xFFFF);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    putU16(b, kVfIndex, 0);
    putU16(b, kVfCount, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
  SUBCASE("data outside the frame") {
    auto b = good;
    putU32(b, kVfOffset, 1001);  // 1001 + 300 > 1300
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    putU32(b, kVfOffset, 1000);  // ends exactly at the frame's end
    CHECK(decodeBytes(b) == DecodeError::kOk);
    putU32(b, kVfOffset, 0xFFFFFFF0u);  // would wrap in 32 bits
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    putU32(b, kVfFrameBytes, 299);  // shorter than this fragment alone
    putU32(b, kVfOffset, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
  SUBCASE("frame larger than kMaxFrameBytes") {
    auto b = good;
    putU32(b, kVfFrameBytes, kMaxFrameBytes);
    CHECK(decodeBytes(b) == DecodeError::kOk);
    putU32(b, kVfFrameBytes, kMaxFrameBytes + 1);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    putU32(b, kVfFrameBytes, 0xFFFFFFFFu);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
  SUBCASE("zero width or height") {
    auto b = good;
    putU16(b, kVfWidth, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    putU16(b, kVfHeight, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
  SUBCASE("unknown codec") {
    auto b = good;
    for (const int c : {0, 2, 255}) {
      b[kVfCodec] = static_cast<uint8_t>(c);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("reserved bits") {
    auto b = good;
    b[kVfReserved + 1] = 0x80;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = good;
    b[6] = 1;  // header flags
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
  }
}

TEST_CASE("each kind of malformed datagram is rejected with its own reason") {
  const auto good = encoded(sampleCommand());
  SUBCASE("truncated") {
    CHECK(decodeBytes({}) == DecodeError::kTruncated);
    CHECK(decodeBytes(std::vector<uint8_t>(good.begin(), good.begin() + 10)) ==
          DecodeError::kTruncated);
  }
  SUBCASE("oversized") {
    CHECK(decodeBytes(std::vector<uint8_t>(kMaxDatagram + 1)) == DecodeError::kOversized);
  }
  SUBCASE("foreign") {
    auto b = good;
    b[0] = 'X';
    CHECK(decodeBytes(b) == DecodeError::kBadMagic);
    CHECK(decodeBytes(std::vector<uint8_t>(100, 0xAB)) == DecodeError::kBadMagic);
  }
  SUBCASE("version") {
    auto b = good;
    b[4] = 2;
    CHECK(decodeBytes(b) == DecodeError::kBadVersion);
  }
  SUBCASE("unknown and unsupported types") {
    auto b = good;
    b[5] = 0;
    CHECK(decodeBytes(b) == DecodeError::kUnknownType);
    b[5] = 200;
    CHECK(decodeBytes(b) == DecodeError::kUnknownType);
    // The gaps between the defined ranges and the first byte past them are unknown.
    for (const int t : {10, 15, 21}) {
      CAPTURE(t);
      b[5] = static_cast<uint8_t>(t);
      CHECK(decodeBytes(b) == DecodeError::kUnknownType);
    }
    // Version 1 carries every type it defines; none is kUnsupportedType any more.
    for (const int t : {1, 2, 3, 4, 5, 6, 7, 8, 16, 17, 18, 19, 20}) {
      CAPTURE(t);
      CHECK(payloadSize(static_cast<MsgType>(t)) > 0);
    }
    // A command's bytes labelled as a camera or synchronisation message fail on size, not type.
    for (const MsgType t : {MsgType::kCameraControl, MsgType::kCameraState, MsgType::kMotionReport,
                            MsgType::kArmState}) {
      CAPTURE(static_cast<int>(t));
      b[5] = static_cast<uint8_t>(t);
      CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    }
  }
  SUBCASE("flags and reserved bits") {
    auto b = good;
    b[6] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = good;
    b[15] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    // Reserved padding inside payloads must be zero too.
    b = encoded(sampleFt());
    b.back() = 1;  // last of the FT sample's 7 pad bytes
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = encoded(HeartbeatMsg{Role::kSlave, 1, Pose{}});
    b[kHeaderSize + 2] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = encoded(ClockPingMsg{1, 2});
    b[kHeaderSize + 5] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = encoded(ClockPongMsg{1, 2, 3, 4});
    b[kHeaderSize + 7] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
  }
  SUBCASE("length field against datagram size") {
    auto b = good;
    b.push_back(0);
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
    b = good;
    b.pop_back();
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
  SUBCASE("payload size wrong for the type") {
    auto b = encoded(ClockPingMsg{1, 2});
    b[5] = static_cast<uint8_t>(MsgType::kCommand);  // a ping's 16 bytes labelled as a command
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
  }
  SUBCASE("non-finite numbers") {
    CommandMsg c = sampleCommand();
    c.X_base_hand.p.x() = std::numeric_limits<double>::quiet_NaN();
    CHECK(decodeBytes(encoded(c)) == DecodeError::kNonFinite);
    FtSampleMsg f = sampleFt();
    f.w_sensor.torque_Nm.z() = std::numeric_limits<double>::infinity();
    CHECK(decodeBytes(encoded(f)) == DecodeError::kNonFinite);
  }
  SUBCASE("orientation not a unit quaternion") {
    CommandMsg c = sampleCommand();
    c.X_base_hand.q = Quat(2, 0, 0, 0);
    CHECK(decodeBytes(encoded(c)) == DecodeError::kBadQuaternion);
    FtSampleMsg f = sampleFt();
    f.R_base_sensor = Quat(0, 0, 0, 0);
    CHECK(decodeBytes(encoded(f)) == DecodeError::kBadQuaternion);
  }
  SUBCASE("values out of range") {
    CommandMsg c = sampleCommand();
    c.X_base_hand.p = Vec3(100, 0, 0);
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    auto b = encoded(HeartbeatMsg{Role::kMaster, 0, Pose{}});
    b[kHeaderSize] = 9;  // role
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(ClockPongMsg{1, 0, 10, 5})) == DecodeError::kOutOfRange);
  }
}

TEST_CASE("camera controls round-trip for every op with the documented layout") {
  CHECK(typeOf(zoomControl(1)) == MsgType::kCameraControl);
  CHECK(payloadSize(MsgType::kCameraControl) == CameraControlMsg::kSize);
  CHECK(CameraControlMsg::kSize == 40);

  const auto b = encoded(panTiltStepsControl(-1000, 7), 5, 6);
  REQUIRE(b.size() == kHeaderSize + CameraControlMsg::kSize);
  CHECK(b[5] == 17);
  CHECK(b[12] == CameraControlMsg::kSize);  // payload length
  CHECK(b[kCcOp] == 2);
  CHECK(b[kCcOn] == 0);
  CHECK(getU16(b, kCcPan) == static_cast<uint16_t>(-1000));  // two's complement, little-endian
  CHECK(getU16(b, kCcTilt) == 7);
  CHECK(getU32(b, kCcId) == 11);
  CHECK(std::all_of(b.begin() + kCcReserved, b.begin() + kCcReserved + 4,
                    [](uint8_t x) { return x == 0; }));
  const auto z = encoded(setZoomControl(0.5));
  CHECK(getF64(z, kCcHfov) == 0.5);
  const auto pt = encoded(setPanTiltControl(-1.25, 0.5));
  CHECK(getF64(pt, kCcPanRad) == -1.25);
  CHECK(getF64(pt, kCcTiltRad) == 0.5);
  CHECK(encoded(followControl(true))[kCcOn] == 1);
  CHECK(getU16(encoded(zoomControl(-100)), kCcZoom) == static_cast<uint16_t>(-100));

  const std::vector<CameraControlMsg> controls = {
      zoomControl(100, 0xFFFFFFFFu),
      zoomControl(-100, 0),
      zoomControl(0),
      panTiltStepsControl(1000, -1000),
      panTiltStepsControl(-3, 2),
      setPanTiltControl(std::numbers::pi, -std::numbers::pi / 2),
      setPanTiltControl(-0.1, 0.2),
      followControl(true),
      followControl(false),
      setZoomControl(1e-6),
      setZoomControl(std::nextafter(std::numbers::pi, 0.0)),
  };
  for (const auto& c : controls) {
    CAPTURE(static_cast<int>(c.op));
    Message m;
    REQUIRE(decode(encoded(c, 77, 88), m) == DecodeError::kOk);
    CHECK(m.header.type == MsgType::kCameraControl);
    CHECK(m.header.seq == 77);
    CHECK(m.header.sender_ns == 88);
    REQUIRE(std::holds_alternative<CameraControlMsg>(m.payload));
    const auto& d = std::get<CameraControlMsg>(m.payload);
    CHECK(d.op == c.op);
    CHECK(d.zoom_steps == c.zoom_steps);
    CHECK(d.pan_steps == c.pan_steps);
    CHECK(d.tilt_steps == c.tilt_steps);
    CHECK(d.pan_rad == c.pan_rad);
    CHECK(d.tilt_rad == c.tilt_rad);
    CHECK(d.hfov_rad == c.hfov_rad);
    CHECK(d.on == c.on);
    CHECK(d.control_id == c.control_id);
  }
}

TEST_CASE("camera state round-trips with the documented layout") {
  CHECK(typeOf(sampleCameraState()) == MsgType::kCameraState);
  CHECK(payloadSize(MsgType::kCameraState) == CameraStateMsg::kSize);
  CHECK(CameraStateMsg::kSize == 48);

  const CameraStateMsg s = sampleCameraState();
  const auto b = encoded(s, 9, -9);
  REQUIRE(b.size() == kHeaderSize + CameraStateMsg::kSize);
  CHECK(b[5] == 18);
  CHECK(b[12] == CameraStateMsg::kSize);
  CHECK(getF64(b, kCsPan) == s.pan_rad);
  CHECK(getF64(b, kCsTilt) == s.tilt_rad);
  CHECK(getF64(b, kCsHfov) == s.hfov_rad);
  CHECK(getU32(b, kCsControlId) == s.last_control_id);
  CHECK(getU32(b, kCsFrames) == s.frames_sent);
  CHECK(getU32(b, kCsFps) == std::bit_cast<uint32_t>(s.fps));
  CHECK(getU16(b, kCsWidth) == 1280);
  CHECK(getU16(b, kCsHeight) == 720);
  CHECK(b[kCsQuality] == 80);
  CHECK(b[kCsFollow] == 1);
  CHECK(std::all_of(b.begin() + kCsReserved, b.end(), [](uint8_t x) { return x == 0; }));

  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  CHECK(m.header.type == MsgType::kCameraState);
  CHECK(m.header.seq == 9);
  CHECK(m.header.sender_ns == -9);
  REQUIRE(std::holds_alternative<CameraStateMsg>(m.payload));
  const auto& d = std::get<CameraStateMsg>(m.payload);
  CHECK(d.pan_rad == s.pan_rad);
  CHECK(d.tilt_rad == s.tilt_rad);
  CHECK(d.hfov_rad == s.hfov_rad);
  CHECK(d.follow_hand == s.follow_hand);
  CHECK(d.last_control_id == s.last_control_id);
  CHECK(d.width == s.width);
  CHECK(d.height == s.height);
  CHECK(d.fps == s.fps);
  CHECK(d.quality == s.quality);
  CHECK(d.frames_sent == s.frames_sent);

  SUBCASE("range limits are inclusive where documented") {
    CameraStateMsg e = s;
    e.pan_rad = -std::numbers::pi;
    e.tilt_rad = std::numbers::pi / 2;
    e.fps = kMaxCameraFps;
    e.quality = 1;
    e.follow_hand = false;
    e.width = 1;
    e.height = 0xFFFF;
    CHECK(decodeBytes(encoded(e)) == DecodeError::kOk);
    e.quality = 100;
    CHECK(decodeBytes(encoded(e)) == DecodeError::kOk);
  }
}

TEST_CASE("malformed camera controls are rejected with their reasons") {
  SUBCASE("wrong payload size") {
    auto b = encoded(zoomControl(1));
    b.push_back(0);
    putU16(b, 12, static_cast<uint16_t>(CameraControlMsg::kSize + 1));
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b.resize(b.size() - 2);
    putU16(b, 12, static_cast<uint16_t>(CameraControlMsg::kSize - 1));
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    // A camera state's 48 bytes labelled as a control.
    b = encoded(sampleCameraState());
    b[5] = static_cast<uint8_t>(MsgType::kCameraControl);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
  }
  SUBCASE("nonzero reserved bytes") {
    for (size_t i = 0; i < 4; ++i) {
      auto b = encoded(zoomControl(1));
      b[kCcReserved + i] = 0x01;
      CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    }
  }
  SUBCASE("non-finite numbers") {
    for (const double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()}) {
      CHECK(decodeBytes(encoded(setPanTiltControl(bad, 0.0))) == DecodeError::kNonFinite);
      CHECK(decodeBytes(encoded(setPanTiltControl(0.0, bad))) == DecodeError::kNonFinite);
      CHECK(decodeBytes(encoded(setZoomControl(bad))) == DecodeError::kNonFinite);
      // Even in a field the op does not use.
      CameraControlMsg c = zoomControl(1);
      c.hfov_rad = bad;
      CHECK(decodeBytes(encoded(c)) == DecodeError::kNonFinite);
    }
  }
  SUBCASE("unknown op") {
    auto b = encoded(zoomControl(1));
    for (const int op : {0, 6, 17, 255}) {
      CAPTURE(op);
      b[kCcOp] = static_cast<uint8_t>(op);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("steps out of range") {
    CHECK(decodeBytes(encoded(zoomControl(101))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(zoomControl(-101))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(zoomControl(std::numeric_limits<int16_t>::min()))) ==
          DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(panTiltStepsControl(1001, 0))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(panTiltStepsControl(0, -1001))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(panTiltStepsControl(std::numeric_limits<int16_t>::min(), 0))) ==
          DecodeError::kOutOfRange);
  }
  SUBCASE("angles out of range") {
    const double pi = std::numbers::pi;
    CHECK(decodeBytes(encoded(setPanTiltControl(std::nextafter(pi, 4.0), 0.0))) ==
          DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setPanTiltControl(-3.2, 0.0))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setPanTiltControl(0.0, pi / 2 + 1e-9))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setPanTiltControl(0.0, -2.0))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setZoomControl(0.0))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setZoomControl(-0.5))) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(setZoomControl(pi))) == DecodeError::kOutOfRange);
  }
  SUBCASE("on flag not 0 or 1") {
    auto b = encoded(followControl(true));
    b[kCcOn] = 2;
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
  SUBCASE("fields the op does not use must be zero") {
    CameraControlMsg c = zoomControl(1);
    c.pan_steps = 1;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = panTiltStepsControl(1, 1);
    c.zoom_steps = 1;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = panTiltStepsControl(1, 1);
    c.pan_rad = 0.1;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = setPanTiltControl(0.1, 0.1);
    c.tilt_steps = -1;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = setPanTiltControl(0.1, 0.1);
    c.hfov_rad = 1.0;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = setZoomControl(1.0);
    c.tilt_rad = 0.1;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = setZoomControl(1.0);
    c.on = true;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    c = followControl(false);
    c.zoom_steps = 2;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOutOfRange);
    // -0.0 is zero.
    c = zoomControl(1);
    c.pan_rad = -0.0;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kOk);
  }
}

TEST_CASE("malformed camera states are rejected with their reasons") {
  const auto good = encoded(sampleCameraState());
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("wrong payload size") {
    auto b = good;
    b.pop_back();
    putU16(b, 12, static_cast<uint16_t>(CameraStateMsg::kSize - 1));
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = encoded(zoomControl(1));  // a control's 40 bytes labelled as a state
    b[5] = static_cast<uint8_t>(MsgType::kCameraState);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = good;
    b.pop_back();  // length field left at 48
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
  SUBCASE("nonzero reserved bytes") {
    for (size_t i = 0; i < 6; ++i) {
      auto b = good;
      b[kCsReserved + i] = 0x80;
      CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    }
  }
  SUBCASE("non-finite numbers") {
    for (const size_t at : {kCsPan, kCsTilt, kCsHfov}) {
      auto b = good;
      putF64(b, at, std::numeric_limits<double>::quiet_NaN());
      CHECK(decodeBytes(b) == DecodeError::kNonFinite);
      putF64(b, at, -std::numeric_limits<double>::infinity());
      CHECK(decodeBytes(b) == DecodeError::kNonFinite);
    }
    auto b = good;
    putF32(b, kCsFps, std::numeric_limits<float>::quiet_NaN());
    CHECK(decodeBytes(b) == DecodeError::kNonFinite);
    putF32(b, kCsFps, std::numeric_limits<float>::infinity());
    CHECK(decodeBytes(b) == DecodeError::kNonFinite);
  }
  SUBCASE("values out of range") {
    const double pi = std::numbers::pi;
    auto b = good;
    putF64(b, kCsPan, std::nextafter(pi, 4.0));
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    putF64(b, kCsTilt, -pi / 2 - 1e-9);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    for (const double hfov : {0.0, -0.1, pi, 4.0}) {
      b = good;
      putF64(b, kCsHfov, hfov);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
    for (const float fps : {0.0f, -30.0f, std::nextafter(kMaxCameraFps, 2000.0f)}) {
      b = good;
      putF32(b, kCsFps, fps);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
    b = good;
    putU16(b, kCsWidth, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    putU16(b, kCsHeight, 0);
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    for (const int q : {0, 101, 255}) {
      b = good;
      b[kCsQuality] = static_cast<uint8_t>(q);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
    b = good;
    b[kCsFollow] = 2;
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
  }
}

TEST_CASE("a command carries its flags: kCommandReportResult round-trips, other bits are refused") {
  // A command written the way the engines write one, without flags, reports only motions.
  const CommandMsg plain{sampleCommand().X_base_hand, kButtonClutch};
  CHECK(plain.flags == 0);
  const auto pb = encoded(plain);
  CHECK(getU32(pb, kCmdFlags) == 0);
  Message m;
  REQUIRE(decode(pb, m) == DecodeError::kOk);
  CHECK(std::get<CommandMsg>(m.payload).flags == 0);

  CommandMsg c = sampleCommand();
  c.flags = kCommandReportResult;
  const auto b = encoded(c);
  REQUIRE(b.size() == kHeaderSize + 64);
  CHECK(getU32(b, kCmdButtons) == (kButtonClutch | kButtonGripper));
  CHECK(getU32(b, kCmdFlags) == 1);
  REQUIRE(decode(b, m) == DecodeError::kOk);
  const auto& d = std::get<CommandMsg>(m.payload);
  CHECK(d.flags == kCommandReportResult);
  CHECK(d.buttons == c.buttons);
  checkSamePose(d.X_base_hand, c.X_base_hand);

  // Every undefined bit is refused, alone or beside the defined one.
  for (uint32_t bit = 1; bit < 32; ++bit) {
    CAPTURE(bit);
    c.flags = 1u << bit;
    CHECK(decodeBytes(encoded(c)) == DecodeError::kBadFlags);
    c.flags = kCommandReportResult | (1u << bit);
    CHECK(decodeBytes(encoded(c)) == DecodeError::kBadFlags);
  }
  c.flags = 0xFFFFFFFFu;
  CHECK(decodeBytes(encoded(c)) == DecodeError::kBadFlags);
}

TEST_CASE("motion reports round-trip every field with the documented layout") {
  CHECK(typeOf(sampleMotionReport()) == MsgType::kMotionReport);
  CHECK(payloadSize(MsgType::kMotionReport) == MotionReportMsg::kSize);
  CHECK(MotionReportMsg::kSize == 204);

  const MotionReportMsg r = sampleMotionReport();
  const auto b = encoded(r, 31, -31);
  REQUIRE(b.size() == kHeaderSize + MotionReportMsg::kSize);
  CHECK(b[5] == 19);
  CHECK(getU16(b, 12) == MotionReportMsg::kSize);
  CHECK(b[kMrEvent] == 2);
  CHECK(std::all_of(b.begin() + kMrReserved1, b.begin() + kMrReserved1 + 3,
                    [](uint8_t x) { return x == 0; }));
  CHECK(getU32(b, kMrMotionId) == r.motion_id);
  CHECK(getU32(b, kMrCommandSeq) == r.command_seq);
  CHECK(getU32(b, kMrReplans) == r.replans);
  CHECK(std::all_of(b.begin() + kMrReserved2, b.begin() + kMrReserved2 + 4,
                    [](uint8_t x) { return x == 0; }));
  CHECK(static_cast<int64_t>(getU64(b, kMrSentNs)) == r.command_sent_ns);
  CHECK(static_cast<int64_t>(getU64(b, kMrReceivedNs)) == r.command_received_ns);
  CHECK(static_cast<int64_t>(getU64(b, kMrMotionStartNs)) == r.motion_start_ns);
  CHECK(static_cast<int64_t>(getU64(b, kMrSegmentStartNs)) == r.segment_start_ns);
  CHECK(static_cast<int64_t>(getU64(b, kMrEventNs)) == r.event_ns);
  checkPoseAt(b, kMrStart, r.X_start);
  checkPoseAt(b, kMrFinal, r.X_final);
  for (size_t i = 0; i < 3; ++i) {
    CHECK(getF64(b, kMrSegmentP + 8 * i) == r.p_segment_start[static_cast<int>(i)]);
  }
  CHECK(getF64(b, kMrLmm) == r.L_mm);
  CHECK(kMrLmm + 8 == b.size());

  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  CHECK(m.header.type == MsgType::kMotionReport);
  CHECK(m.header.seq == 31);
  CHECK(m.header.sender_ns == -31);
  REQUIRE(std::holds_alternative<MotionReportMsg>(m.payload));
  const auto& d = std::get<MotionReportMsg>(m.payload);
  CHECK(d.event == r.event);
  CHECK(d.motion_id == r.motion_id);
  CHECK(d.command_seq == r.command_seq);
  CHECK(d.replans == r.replans);
  CHECK(d.command_sent_ns == r.command_sent_ns);
  CHECK(d.command_received_ns == r.command_received_ns);
  CHECK(d.motion_start_ns == r.motion_start_ns);
  CHECK(d.segment_start_ns == r.segment_start_ns);
  CHECK(d.event_ns == r.event_ns);
  checkSamePose(d.X_start, r.X_start);
  checkSamePose(d.X_final, r.X_final);
  CHECK(d.p_segment_start == r.p_segment_start);
  CHECK(d.L_mm == r.L_mm);

  SUBCASE("every event") {
    for (const MotionEvent e :
         {MotionEvent::kStarted, MotionEvent::kCompleted, MotionEvent::kStopped,
          MotionEvent::kUnchanged, MotionEvent::kRefused}) {
      CAPTURE(static_cast<int>(e));
      MotionReportMsg x = r;
      x.event = e;
      REQUIRE(decode(encoded(x), m) == DecodeError::kOk);
      CHECK(std::get<MotionReportMsg>(m.payload).event == e);
    }
  }
  SUBCASE("range limits are inclusive") {
    MotionReportMsg x = r;
    x.L_mm = 0.0;
    x.X_start.p = Vec3(kMaxCommandRange_m, 0, 0);
    x.X_final.p = Vec3(0, -kMaxCommandRange_m, 0);
    x.p_segment_start = Vec3(0, 0, kMaxCommandRange_m);
    CHECK(decodeBytes(encoded(x)) == DecodeError::kOk);
    x.L_mm = kMaxMotionDistance_mm;
    CHECK(decodeBytes(encoded(x)) == DecodeError::kOk);
    CHECK(kMaxMotionDistance_mm == 1e4);
  }
}

TEST_CASE("malformed motion reports are rejected with their reasons") {
  const auto good = encoded(sampleMotionReport());
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("wrong payload size") {
    auto b = good;
    b.pop_back();
    putU16(b, 12, static_cast<uint16_t>(MotionReportMsg::kSize - 1));
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = encoded(sampleArmState());  // an arm state's 120 bytes labelled as a report
    b[5] = static_cast<uint8_t>(MsgType::kMotionReport);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = good;
    b.pop_back();  // length field left at 204
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
  SUBCASE("unknown event") {
    for (const int e : {0, 6, 19, 255}) {
      CAPTURE(e);
      auto b = good;
      b[kMrEvent] = static_cast<uint8_t>(e);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("nonzero reserved bytes") {
    for (const size_t at : {kMrReserved1, kMrReserved1 + 1, kMrReserved1 + 2, kMrReserved2,
                            kMrReserved2 + 1, kMrReserved2 + 2, kMrReserved2 + 3}) {
      CAPTURE(at);
      auto b = good;
      b[at] = 0x01;
      CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    }
  }
  SUBCASE("non-finite numbers in any float64 field") {
    // The poses, the segment's start position and L: 18 float64 from kMrStart to the end.
    for (size_t at = kMrStart; at < good.size(); at += 8) {
      CAPTURE(at);
      for (const double bad :
           {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
            -std::numeric_limits<double>::infinity()}) {
        auto b = good;
        putF64(b, at, bad);
        CHECK(decodeBytes(b) == DecodeError::kNonFinite);
      }
    }
  }
  SUBCASE("orientation not a unit quaternion") {
    MotionReportMsg r = sampleMotionReport();
    r.X_start.q = Quat(2, 0, 0, 0);
    CHECK(decodeBytes(encoded(r)) == DecodeError::kBadQuaternion);
    r = sampleMotionReport();
    r.X_final.q = Quat(0, 0, 0, 0);
    CHECK(decodeBytes(encoded(r)) == DecodeError::kBadQuaternion);
    // The same tolerance as a command's target.
    for (const double w : {1.0009, 0.9991, 1.0011, 0.9989}) {
      CAPTURE(w);
      CommandMsg c = sampleCommand();
      c.X_base_hand.q = Quat(w, 0, 0, 0);
      r = sampleMotionReport();
      r.X_final.q = Quat(w, 0, 0, 0);
      CHECK(decodeBytes(encoded(r)) == decodeBytes(encoded(c)));
    }
  }
  SUBCASE("values out of range") {
    const double beyond = std::nextafter(kMaxCommandRange_m, 10.0);
    MotionReportMsg r = sampleMotionReport();
    r.X_start.p = Vec3(beyond, 0, 0);
    CHECK(decodeBytes(encoded(r)) == DecodeError::kOutOfRange);
    r = sampleMotionReport();
    r.X_final.p = Vec3(0, 0, -beyond);
    CHECK(decodeBytes(encoded(r)) == DecodeError::kOutOfRange);
    r = sampleMotionReport();
    r.p_segment_start = Vec3(4, 4, 0);
    CHECK(decodeBytes(encoded(r)) == DecodeError::kOutOfRange);
    for (const double L : {-1e-9, -1.0, std::nextafter(kMaxMotionDistance_mm, 2e4), 1e300}) {
      CAPTURE(L);
      r = sampleMotionReport();
      r.L_mm = L;
      CHECK(decodeBytes(encoded(r)) == DecodeError::kOutOfRange);
    }
  }
}

TEST_CASE("arm states round-trip every field with the documented layout") {
  CHECK(typeOf(sampleArmState()) == MsgType::kArmState);
  CHECK(payloadSize(MsgType::kArmState) == ArmStateMsg::kSize);
  CHECK(ArmStateMsg::kSize == 120);

  const ArmStateMsg a = sampleArmState();
  const auto b = encoded(a, 41, 42);
  REQUIRE(b.size() == kHeaderSize + ArmStateMsg::kSize);
  CHECK(b[5] == 20);
  CHECK(getU16(b, 12) == ArmStateMsg::kSize);
  CHECK(static_cast<int64_t>(getU64(b, kAsSampledNs)) == a.sampled_ns);
  checkPoseAt(b, kAsPose, a.X_base_hand);
  for (size_t i = 0; i < kArmJoints; ++i) {
    CHECK(getF64(b, kAsJoints + 8 * i) == a.q[static_cast<int>(i)]);
  }
  CHECK(getU32(b, kAsMotionId) == a.motion_id);
  CHECK(b[kAsMoving] == 1);
  CHECK(std::all_of(b.begin() + kAsReserved, b.end(), [](uint8_t x) { return x == 0; }));
  CHECK(kAsReserved + 3 == b.size());

  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  CHECK(m.header.type == MsgType::kArmState);
  CHECK(m.header.seq == 41);
  CHECK(m.header.sender_ns == 42);
  REQUIRE(std::holds_alternative<ArmStateMsg>(m.payload));
  const auto& d = std::get<ArmStateMsg>(m.payload);
  CHECK(d.sampled_ns == a.sampled_ns);
  checkSamePose(d.X_base_hand, a.X_base_hand);
  CHECK(d.q == a.q);
  CHECK(d.motion_id == a.motion_id);
  CHECK(d.moving);

  SUBCASE("at rest, and the range limits are inclusive") {
    ArmStateMsg x = a;
    x.moving = false;
    x.X_base_hand.p = Vec3(0, kMaxCommandRange_m, 0);
    x.q.setConstant(-kMaxJointAngle_rad);
    x.q[3] = kMaxJointAngle_rad;
    const auto xb = encoded(x);
    CHECK(xb[kAsMoving] == 0);
    REQUIRE(decode(xb, m) == DecodeError::kOk);
    CHECK_FALSE(std::get<ArmStateMsg>(m.payload).moving);
    CHECK(std::get<ArmStateMsg>(m.payload).q == x.q);
    CHECK(kMaxJointAngle_rad == 4 * std::numbers::pi);
  }
}

TEST_CASE("malformed arm states are rejected with their reasons") {
  const auto good = encoded(sampleArmState());
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("wrong payload size") {
    auto b = good;
    b.push_back(0);
    putU16(b, 12, static_cast<uint16_t>(ArmStateMsg::kSize + 1));
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = encoded(sampleMotionReport());  // a report's 204 bytes labelled as an arm state
    b[5] = static_cast<uint8_t>(MsgType::kArmState);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = good;
    b.push_back(0);  // length field left at 120
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
  SUBCASE("nonzero reserved bytes") {
    for (size_t i = 0; i < 3; ++i) {
      auto b = good;
      b[kAsReserved + i] = 0x40;
      CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    }
  }
  SUBCASE("moving not 0 or 1") {
    for (const int v : {2, 0x80, 255}) {
      auto b = good;
      b[kAsMoving] = static_cast<uint8_t>(v);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("non-finite numbers in any float64 field") {
    // The pose and the joint angles: 13 float64 from kAsPose to the motion id.
    for (size_t at = kAsPose; at < kAsMotionId; at += 8) {
      CAPTURE(at);
      for (const double bad :
           {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
            -std::numeric_limits<double>::infinity()}) {
        auto b = good;
        putF64(b, at, bad);
        CHECK(decodeBytes(b) == DecodeError::kNonFinite);
      }
    }
  }
  SUBCASE("orientation not a unit quaternion") {
    ArmStateMsg a = sampleArmState();
    a.X_base_hand.q = Quat(0.5, 0.5, 0.5, 0.0);
    CHECK(decodeBytes(encoded(a)) == DecodeError::kBadQuaternion);
    a.X_base_hand.q = Quat(0, 0, 0, 0);
    CHECK(decodeBytes(encoded(a)) == DecodeError::kBadQuaternion);
  }
  SUBCASE("values out of range") {
    ArmStateMsg a = sampleArmState();
    a.X_base_hand.p = Vec3(-std::nextafter(kMaxCommandRange_m, 10.0), 0, 0);
    CHECK(decodeBytes(encoded(a)) == DecodeError::kOutOfRange);
    for (int i = 0; i < kArmJoints; ++i) {
      CAPTURE(i);
      for (const double v : {std::nextafter(kMaxJointAngle_rad, 20.0),
                             -std::nextafter(kMaxJointAngle_rad, 20.0), 1e6}) {
        a = sampleArmState();
        a.q[i] = v;
        CHECK(decodeBytes(encoded(a)) == DecodeError::kOutOfRange);
      }
    }
  }
}

TEST_CASE("e-stop requests round-trip with the documented layout") {
  CHECK(typeOf(EStopMsg{}) == MsgType::kEStop);
  CHECK(payloadSize(MsgType::kEStop) == EStopMsg::kSize);
  CHECK(EStopMsg::kSize == 8);
  for (const EStopAction a : {EStopAction::kEngage, EStopAction::kClear}) {
    CAPTURE(static_cast<int>(a));
    const auto b = encoded(EStopMsg{a, 0x11223344u}, 12, 34);
    REQUIRE(b.size() == kHeaderSize + EStopMsg::kSize);
    CHECK(b[5] == 6);
    CHECK(getU16(b, 12) == EStopMsg::kSize);
    CHECK(b[kHeaderSize] == static_cast<uint8_t>(a));
    CHECK(std::all_of(b.begin() + kHeaderSize + 1, b.begin() + kHeaderSize + 4,
                      [](uint8_t x) { return x == 0; }));
    CHECK(getU32(b, kHeaderSize + 4) == 0x11223344u);
    Message m;
    REQUIRE(decode(b, m) == DecodeError::kOk);
    CHECK(m.header.type == MsgType::kEStop);
    CHECK(m.header.seq == 12);
    CHECK(m.header.sender_ns == 34);
    REQUIRE(std::holds_alternative<EStopMsg>(m.payload));
    CHECK(std::get<EStopMsg>(m.payload).action == a);
    CHECK(std::get<EStopMsg>(m.payload).request_id == 0x11223344u);
  }
  CHECK(static_cast<int>(EStopAction::kEngage) == 1);
  CHECK(static_cast<int>(EStopAction::kClear) == 2);
}

TEST_CASE("malformed e-stop requests are rejected with their reasons") {
  const auto good = encoded(EStopMsg{EStopAction::kEngage, 5});
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("unknown action") {
    for (const int v : {0, 3, 0x80, 255}) {
      CAPTURE(v);
      auto b = good;
      b[kHeaderSize] = static_cast<uint8_t>(v);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("nonzero reserved bytes") {
    for (size_t i = 1; i < 4; ++i) {
      auto b = good;
      b[kHeaderSize + i] = 1;
      CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    }
  }
  SUBCASE("wrong payload size") {
    auto b = encoded(ClockPingMsg{1, 2});  // 16 bytes labelled as an e-stop
    b[5] = static_cast<uint8_t>(MsgType::kEStop);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
    b = good;
    b.push_back(0);
    CHECK(decodeBytes(b) == DecodeError::kLengthMismatch);
  }
}

TEST_CASE("safety states round-trip with the documented layout") {
  CHECK(typeOf(SafetyStateMsg{}) == MsgType::kSafetyState);
  CHECK(payloadSize(MsgType::kSafetyState) == SafetyStateMsg::kSize);
  CHECK(SafetyStateMsg::kSize == 16);
  const SafetyStateMsg s{true, SafetyStop::kJointSpeed, 0xA1A2A3A4u, 0xB1B2B3B4u, 0xC1C2C3C4u};
  const auto b = encoded(s, 3, 4);
  REQUIRE(b.size() == kHeaderSize + SafetyStateMsg::kSize);
  CHECK(b[5] == 7);
  CHECK(b[kHeaderSize] == 1);
  CHECK(b[kHeaderSize + 1] == 5);
  CHECK(getU16(b, kHeaderSize + 2) == 0);
  CHECK(getU32(b, kHeaderSize + 4) == 0xA1A2A3A4u);
  CHECK(getU32(b, kHeaderSize + 8) == 0xB1B2B3B4u);
  CHECK(getU32(b, kHeaderSize + 12) == 0xC1C2C3C4u);
  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  REQUIRE(std::holds_alternative<SafetyStateMsg>(m.payload));
  const auto& d = std::get<SafetyStateMsg>(m.payload);
  CHECK(d.estop_engaged);
  CHECK(d.last_stop == SafetyStop::kJointSpeed);
  CHECK(d.last_estop_id == s.last_estop_id);
  CHECK(d.stops == s.stops);
  CHECK(d.refused == s.refused);
  CHECK_FALSE(d.resume_guard);
  SafetyStateMsg guarded;
  guarded.resume_guard = true;
  const auto g = encoded(guarded);
  CHECK(g[kHeaderSize + 2] == 1);
  REQUIRE(decode(g, m) == DecodeError::kOk);
  CHECK(std::get<SafetyStateMsg>(m.payload).resume_guard);
  // Every reason round-trips, and has its own snake_case name.
  std::vector<std::string> names;
  for (int r = 0; r <= static_cast<int>(SafetyStop::kDevice); ++r) {
    CAPTURE(r);
    SafetyStateMsg x;
    x.last_stop = static_cast<SafetyStop>(r);
    REQUIRE(decode(encoded(x), m) == DecodeError::kOk);
    CHECK(std::get<SafetyStateMsg>(m.payload).last_stop == x.last_stop);
    CHECK_FALSE(std::get<SafetyStateMsg>(m.payload).estop_engaged);
    const std::string n = safetyStopName(x.last_stop);
    CHECK(n.find_first_not_of("abcdefghijklmnopqrstuvwxyz_") == std::string::npos);
    for (const auto& o : names) CHECK(o != n);
    names.push_back(n);
  }
}

TEST_CASE("malformed safety states are rejected with their reasons") {
  const auto good = encoded(SafetyStateMsg{true, SafetyStop::kEStop, 1, 2, 3});
  REQUIRE(decodeBytes(good) == DecodeError::kOk);
  SUBCASE("engaged not 0 or 1, unknown stop reason") {
    for (const int v : {2, 255}) {
      auto b = good;
      b[kHeaderSize] = static_cast<uint8_t>(v);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
    for (const int v : {8, 200}) {
      auto b = good;
      b[kHeaderSize + 1] = static_cast<uint8_t>(v);
      CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    }
  }
  SUBCASE("resume guard not 0 or 1, nonzero reserved byte") {
    auto b = good;
    b[kHeaderSize + 2] = 2;
    CHECK(decodeBytes(b) == DecodeError::kOutOfRange);
    b = good;
    b[kHeaderSize + 3] = 0x10;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
  }
  SUBCASE("wrong payload size") {
    auto b = encoded(EStopMsg{});  // 8 bytes labelled as a safety state
    b[5] = static_cast<uint8_t>(MsgType::kSafetyState);
    CHECK(decodeBytes(b) == DecodeError::kBadPayloadSize);
  }
}

TEST_CASE("every truncation of every message type is rejected") {
  CommandMsg reporting = sampleCommand();
  reporting.flags = kCommandReportResult;
  const std::vector<Payload> payloads = {
      sampleCommand(),
      reporting,
      sampleFt(),
      HeartbeatMsg{Role::kSlave, 99, Pose{}},
      ClockPingMsg{5, 6},
      ClockPongMsg{5, 6, 7, 8},
      sampleVideo(),
      zoomControl(-3),
      sampleCameraState(),
      sampleMotionReport(),
      sampleArmState(),
      EStopMsg{EStopAction::kEngage, 9},
      SafetyStateMsg{true, SafetyStop::kWatchdog, 1, 2, 3},
  };
  for (const auto& p : payloads) {
    const auto full = encoded(p);
    const MsgType type = typeOf(p);
    CAPTURE(static_cast<int>(type));
    for (size_t n = 0; n < full.size(); ++n) {
      CAPTURE(n);
      // An exact-size copy, so that AddressSanitizer catches a read past its end.
      std::unique_ptr<uint8_t[]> exact(new uint8_t[n + 1]);
      std::copy(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(n), exact.get());
      Message m;
      const DecodeError e = decode(std::span<const uint8_t>(exact.get(), n), m);
      CHECK(e == (n < kHeaderSize ? DecodeError::kTruncated : DecodeError::kLengthMismatch));
      // With the length field made to agree, the payload is too short for its type (a video
      // fragment's fixed part only: its data may be any length).
      const size_t fixed_end = kHeaderSize + payloadSize(type);
      if (n >= kHeaderSize && n < fixed_end) {
        const auto len = static_cast<uint16_t>(n - kHeaderSize);
        exact[12] = static_cast<uint8_t>(len);
        exact[13] = static_cast<uint8_t>(len >> 8);
        CHECK(decode(std::span<const uint8_t>(exact.get(), n), m) == DecodeError::kBadPayloadSize);
      }
    }
  }
}

TEST_CASE("random and mutated input never reads out of bounds and is always classified") {
  std::mt19937_64 rng(1234);
  const std::vector<std::vector<uint8_t>> seeds = {
      encoded(sampleCommand()),
      encoded(sampleFt()),
      encoded(HeartbeatMsg{Role::kSlave, 1, Pose{}}),
      encoded(ClockPongMsg{1, 2, 3, 4}),
      encoded(sampleVideo()),
      encoded(zoomControl(5)),
      encoded(setPanTiltControl(0.5, -0.25)),
      encoded(sampleCameraState()),
      encoded(sampleMotionReport()),
      encoded(sampleArmState()),
      encoded(EStopMsg{EStopAction::kEngage, 77}),
      encoded(SafetyStateMsg{false, SafetyStop::kHandSpeed, 1, 2, 3}),
      encoded(CommandMsg{Pose{}, 0, kCommandReportResult})};
  RejectCounters counts;
  for (int i = 0; i < 200000; ++i) {
    std::vector<uint8_t> b = seeds[static_cast<size_t>(i) % seeds.size()];
    // Flip, truncate or extend at random; each datagram lives in its own exact-size buffer so
    // that AddressSanitizer would catch a read past it.
    const int mutations = 1 + static_cast<int>(rng() % 4);
    for (int k = 0; k < mutations; ++k) {
      switch (rng() % 3) {
        case 0:
          if (!b.empty()) b[rng() % b.size()] ^= static_cast<uint8_t>(1u << (rng() % 8));
          break;
        case 1: b.resize(rng() % (b.size() + 1)); break;
        default: b.push_back(static_cast<uint8_t>(rng())); break;
      }
    }
    std::unique_ptr<uint8_t[]> exact(new uint8_t[b.size() + (b.empty() ? 1 : 0)]);
    std::copy(b.begin(), b.end(), exact.get());
    Message m;
    const DecodeError e = decode(std::span<const uint8_t>(exact.get(), b.size()), m);
    REQUIRE(static_cast<size_t>(e) < kDecodeErrorCount);
    if (const auto* v = std::get_if<VideoFragmentMsg>(&m.payload); v && e == DecodeError::kOk) {
      // A decoded fragment's data lies inside the datagram and inside its frame.
      REQUIRE(v->data.data() >= exact.get());
      REQUIRE(v->data.data() + v->data.size() == exact.get() + b.size());
      REQUIRE(uint64_t{v->offset} + v->data.size() <= v->frame_bytes);
      REQUIRE(v->fragment_index < v->fragment_count);
    }
    counts.count(e);
  }
  CHECK(counts.total() > 100000);           // most mutations are caught
  CHECK(counts.get(DecodeError::kOk) > 0);  // some flips land in free payload bits
}

TEST_CASE("reason names are unique and snake_case") {
  std::vector<std::string> names;
  for (size_t i = 0; i < kDecodeErrorCount; ++i) {
    const std::string n = decodeErrorName(static_cast<DecodeError>(i));
    CHECK(n.find_first_not_of("abcdefghijklmnopqrstuvwxyz_") == std::string::npos);
    for (const auto& o : names) CHECK(o != n);
    names.push_back(n);
  }
}

TEST_CASE("port energies round-trip with the documented layout; bad values are refused") {
  CHECK(typeOf(EnergyMsg{}) == MsgType::kEnergy);
  CHECK(payloadSize(MsgType::kEnergy) == EnergyMsg::kSize);
  CHECK(EnergyMsg::kSize == 32);
  const EnergyMsg e{0xA1A2A3A4u, true, 1.5, 0.25, -12};
  const auto b = encoded(e, 3, 4);
  REQUIRE(b.size() == kHeaderSize + EnergyMsg::kSize);
  CHECK(b[5] == 8);
  CHECK(getU32(b, kHeaderSize) == 0xA1A2A3A4u);
  CHECK(getU32(b, kHeaderSize + 4) == 1);  // direct_feedback, then three reserved bytes
  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  const auto& d = std::get<EnergyMsg>(m.payload);
  CHECK(d.epoch == e.epoch);
  CHECK(d.direct_feedback);
  CHECK(d.in_J == 1.5);
  CHECK(d.out_J == 0.25);
  CHECK(d.port_ns == -12);
  // Energies are cumulative amounts: never negative, never beyond any session's, always finite.
  for (const double bad : {-1e-9, kMaxPortEnergy_J * 2.0}) {
    CAPTURE(bad);
    CHECK(decodeBytes(encoded(EnergyMsg{1, false, bad, 0.0, 0})) == DecodeError::kOutOfRange);
    CHECK(decodeBytes(encoded(EnergyMsg{1, false, 0.0, bad, 0})) == DecodeError::kOutOfRange);
  }
  for (const double bad : {std::nan(""), static_cast<double>(INFINITY)}) {
    CHECK(decodeBytes(encoded(EnergyMsg{1, false, bad, 0.0, 0})) == DecodeError::kNonFinite);
  }
  auto f = b;
  f[kHeaderSize + 4] = 2;  // the flag is 0 or 1
  CHECK(decodeBytes(f) == DecodeError::kOutOfRange);
  auto r = b;
  r[kHeaderSize + 5] = 1;  // a reserved byte
  CHECK(decodeBytes(r) == DecodeError::kBadFlags);
}

TEST_CASE("surface estimates round-trip with the documented layout; bad values are refused") {
  CHECK(typeOf(ModelUpdateMsg{}) == MsgType::kModelUpdate);
  CHECK(payloadSize(MsgType::kModelUpdate) == ModelUpdateMsg::kSize);
  CHECK(ModelUpdateMsg::kSize == 104);
  const ModelUpdateMsg u = sampleModelUpdate();
  const auto b = encoded(u, 3, 4);
  REQUIRE(b.size() == kHeaderSize + ModelUpdateMsg::kSize);
  CHECK(b[5] == 9);
  CHECK(getU32(b, kHeaderSize) == u.estimate_seq);
  CHECK(getU32(b, kHeaderSize + 4) == u.episodes);
  Message m;
  REQUIRE(decode(b, m) == DecodeError::kOk);
  const auto& d = std::get<ModelUpdateMsg>(m.payload);
  CHECK(d.in_contact);
  CHECK(d.touched);
  CHECK(d.normal == u.normal);
  CHECK(d.point == u.point);
  CHECK(d.stiffness_N_per_m == u.stiffness_N_per_m);
  CHECK(d.damping_Ns_per_m == u.damping_Ns_per_m);
  CHECK(d.confidence == u.confidence);
  CHECK(d.force_N == u.force_N);
  CHECK(d.sensed_ns == u.sensed_ns);
  // Out of physical bounds: refused before the master sees it.
  const auto refused = [&](auto mutate) {
    ModelUpdateMsg x = u;
    mutate(x);
    return decodeBytes(encoded(x));
  };
  CHECK(refused([](ModelUpdateMsg& x) { x.normal = Vec3(0, 0, 2); }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.point = Vec3(0, 11.0, 0); }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.stiffness_N_per_m = -1.0; }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.stiffness_N_per_m = 2e6; }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.damping_Ns_per_m = -0.5; }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.confidence = 1.5; }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.force_N = -1.0; }) == DecodeError::kOutOfRange);
  CHECK(refused([](ModelUpdateMsg& x) { x.stiffness_N_per_m = std::nan(""); }) ==
        DecodeError::kNonFinite);
  CHECK(refused([](ModelUpdateMsg& x) { x.normal.x() = INFINITY; }) == DecodeError::kNonFinite);
  auto r = b;
  r[kHeaderSize + 12] = 1;  // a reserved byte
  CHECK(decodeBytes(r) == DecodeError::kBadFlags);
}

TEST_CASE("estimates are admitted in order; late and replayed ones are not, a restart is") {
  tele::net::EstimateOrder order;
  CHECK(order.admit(0xFFFFFFFEu));  // the first is taken, whatever its number
  CHECK(order.admit(0xFFFFFFFFu));
  CHECK(order.admit(2));                  // across the wrap
  CHECK_FALSE(order.admit(2));            // replayed
  CHECK_FALSE(order.admit(0xFFFFFFFFu));  // late
  CHECK_FALSE(order.admit(2 - (tele::net::kModelRestartBehind - 1)));
  CHECK(order.admit(2 - tele::net::kModelRestartBehind));  // a restarted slave's count
  CHECK(order.admit(3 - tele::net::kModelRestartBehind));
}
