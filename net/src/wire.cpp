#include "tele/net/wire.hpp"

#include <bit>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <numbers>

namespace tele::net {

namespace {

constexpr size_t kCommandSize = 3 * 8 + 4 * 8 + 4 + 4;
constexpr size_t kFtSampleSize = 8 + 8 + 6 * 8 + 4 * 8 + 8;
constexpr size_t kHeartbeatSize = 8 + 3 * 8 + 4 * 8;
constexpr size_t kClockPingSize = 16;
constexpr size_t kClockPongSize = 32;
constexpr double kUnitQuatTolerance = 1e-3;
static_assert(kVideoFragmentFixedSize == 4 + 2 + 2 + 8 + 4 + 4 + 2 + 2 + 1 + 1 + 2);
static_assert(kCameraControlSize == 1 + 1 + 2 + 2 + 2 + 4 + 4 + 3 * 8);
static_assert(kCameraStateSize == 3 * 8 + 4 + 4 + 4 + 2 + 2 + 1 + 1 + 6);
static_assert(kMotionReportSize == 1 + 3 + 4 + 4 + 4 + 4 + 5 * 8 + 2 * (3 * 8 + 4 * 8) + 3 * 8 + 8);
static_assert(kArmStateSize == 8 + 3 * 8 + 4 * 8 + kArmJoints * 8 + 4 + 1 + 3);
// typeOf() and encode() know every alternative; a new one must be added to both.
static_assert(kEStopSize == 1 + 3 + 4);
static_assert(kSafetyStateSize == 1 + 1 + 2 + 4 + 4 + 4);
static_assert(std::variant_size_v<Payload> == 12);
constexpr double kPi = std::numbers::pi;
constexpr uint8_t kMinJpegQuality = 1;
constexpr uint8_t kMaxJpegQuality = 100;

// Little-endian writer over a span whose size the caller has checked.
class Writer {
 public:
  explicit Writer(uint8_t* p) : p_(p) {}
  void u8(uint8_t v) { *p_++ = v; }
  void u16(uint16_t v) {
    for (int i = 0; i < 2; ++i) *p_++ = static_cast<uint8_t>(v >> (8 * i));
  }
  void u32(uint32_t v) {
    for (int i = 0; i < 4; ++i) *p_++ = static_cast<uint8_t>(v >> (8 * i));
  }
  void u64(uint64_t v) {
    for (int i = 0; i < 8; ++i) *p_++ = static_cast<uint8_t>(v >> (8 * i));
  }
  void i16(int16_t v) { u16(static_cast<uint16_t>(v)); }
  void i64(int64_t v) { u64(static_cast<uint64_t>(v)); }
  void f32(float v) { u32(std::bit_cast<uint32_t>(v)); }
  void f64(double v) { u64(std::bit_cast<uint64_t>(v)); }
  void vec3(const Vec3& v) {
    for (int i = 0; i < 3; ++i) f64(v[i]);
  }
  void quat(const Quat& q) {
    f64(q.w());
    f64(q.x());
    f64(q.y());
    f64(q.z());
  }
  void zeros(size_t n) {
    std::memset(p_, 0, n);
    p_ += n;
  }
  void bytes(std::span<const uint8_t> b) {
    if (!b.empty()) std::memcpy(p_, b.data(), b.size());
    p_ += b.size();
  }

 private:
  uint8_t* p_;
};

// Little-endian reader; the decoder checks the total size before reading a payload.
class Reader {
 public:
  explicit Reader(const uint8_t* p) : p_(p) {}
  uint8_t u8() { return *p_++; }
  uint16_t u16() {
    uint16_t v = 0;
    for (int i = 0; i < 2; ++i) v |= static_cast<uint16_t>(*p_++ << (8 * i));
    return v;
  }
  uint32_t u32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(*p_++) << (8 * i);
    return v;
  }
  uint64_t u64() {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(*p_++) << (8 * i);
    return v;
  }
  int16_t i16() { return static_cast<int16_t>(u16()); }
  int64_t i64() { return static_cast<int64_t>(u64()); }
  float f32() { return std::bit_cast<float>(u32()); }
  double f64() { return std::bit_cast<double>(u64()); }
  Vec3 vec3() {
    Vec3 v;
    for (int i = 0; i < 3; ++i) v[i] = f64();
    return v;
  }
  Quat quat() {
    const double w = f64(), x = f64(), y = f64(), z = f64();
    return Quat(w, x, y, z);
  }
  // True when the next n bytes (reserved padding) are all zero; consumes them.
  bool zeros(size_t n) {
    bool ok = true;
    for (size_t i = 0; i < n; ++i) ok = ok && *p_++ == 0;
    return ok;
  }
  const uint8_t* here() const { return p_; }

 private:
  const uint8_t* p_;
};

bool unitQuat(const Quat& q) {
  return std::abs(q.norm() - 1.0) <= kUnitQuatTolerance;
}

bool finitePose(const Pose& X) {
  return X.p.allFinite() && X.q.coeffs().allFinite();
}

bool withinRange(const Vec3& p) {
  return p.norm() <= kMaxCommandRange_m;
}

DecodeError checkPose(const Pose& X) {
  if (!finitePose(X)) return DecodeError::kNonFinite;
  if (!unitQuat(X.q)) return DecodeError::kBadQuaternion;
  if (!withinRange(X.p)) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

// The numeric fields of a motion report, each class of fault checked over all of them first, so
// that a report with several faults gets the same reason whichever field holds them.
DecodeError checkMotionReport(const MotionReportMsg& m) {
  if (!finitePose(m.X_start) || !finitePose(m.X_final) || !m.p_segment_start.allFinite() ||
      !std::isfinite(m.L_mm)) {
    return DecodeError::kNonFinite;
  }
  if (!unitQuat(m.X_start.q) || !unitQuat(m.X_final.q)) return DecodeError::kBadQuaternion;
  if (!withinRange(m.X_start.p) || !withinRange(m.X_final.p) || !withinRange(m.p_segment_start)) {
    return DecodeError::kOutOfRange;
  }
  if (!(m.L_mm >= 0.0 && m.L_mm <= kMaxMotionDistance_mm)) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

// The numeric fields of an arm state, in the same order of reasons as a motion report.
DecodeError checkArmState(const ArmStateMsg& s) {
  if (!finitePose(s.X_base_hand) || !s.q.allFinite()) return DecodeError::kNonFinite;
  if (!unitQuat(s.X_base_hand.q)) return DecodeError::kBadQuaternion;
  if (!withinRange(s.X_base_hand.p)) return DecodeError::kOutOfRange;
  if (s.q.cwiseAbs().maxCoeff() > kMaxJointAngle_rad) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

// Range of the fields a camera control's op uses; the other fields must be zero.
DecodeError checkCameraControl(const CameraControlMsg& c, uint8_t on) {
  const bool zoom_steps = c.op == CameraOp::kZoomSteps;
  const bool pan_tilt_steps = c.op == CameraOp::kPanTiltSteps;
  const bool set_pan_tilt = c.op == CameraOp::kSetPanTilt;
  const bool follow = c.op == CameraOp::kFollowHand;
  const bool set_zoom = c.op == CameraOp::kSetZoom;
  // Unused fields carry nothing: a nonzero one is a bug or an attempt to smuggle data.
  if ((!zoom_steps && c.zoom_steps != 0) || (!pan_tilt_steps && c.pan_steps != 0) ||
      (!pan_tilt_steps && c.tilt_steps != 0) || (!set_pan_tilt && c.pan_rad != 0.0) ||
      (!set_pan_tilt && c.tilt_rad != 0.0) || (!set_zoom && c.hfov_rad != 0.0) ||
      (!follow && on != 0)) {
    return DecodeError::kOutOfRange;
  }
  // Used fields within their ranges (int, not int16_t, arithmetic: -(-32768) does not wrap).
  const auto within = [](int16_t v, int16_t limit) { return std::abs(int{v}) <= limit; };
  if (!within(c.zoom_steps, kMaxCameraZoomSteps) || !within(c.pan_steps, kMaxCameraPanTiltSteps) ||
      !within(c.tilt_steps, kMaxCameraPanTiltSteps)) {
    return DecodeError::kOutOfRange;
  }
  if (std::abs(c.pan_rad) > kPi || std::abs(c.tilt_rad) > kPi / 2) return DecodeError::kOutOfRange;
  if (set_zoom && !(c.hfov_rad > 0.0 && c.hfov_rad < kPi)) return DecodeError::kOutOfRange;
  if (on > 1) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

}  // namespace

MsgType typeOf(const Payload& p) noexcept {
  switch (p.index()) {
    case 0: return MsgType::kCommand;
    case 1: return MsgType::kFtSample;
    case 2: return MsgType::kHeartbeat;
    case 3: return MsgType::kClockPing;
    case 4: return MsgType::kClockPong;
    case 5: return MsgType::kVideoFragment;
    case 6: return MsgType::kCameraControl;
    case 7: return MsgType::kCameraState;
    case 8: return MsgType::kMotionReport;
    case 9: return MsgType::kArmState;
    case 10: return MsgType::kEStop;
    default: return MsgType::kSafetyState;
  }
}

const char* decodeErrorName(DecodeError e) noexcept {
  switch (e) {
    case DecodeError::kOk: return "ok";
    case DecodeError::kTruncated: return "truncated";
    case DecodeError::kOversized: return "oversized";
    case DecodeError::kBadMagic: return "bad_magic";
    case DecodeError::kBadVersion: return "bad_version";
    case DecodeError::kUnknownType: return "unknown_type";
    case DecodeError::kUnsupportedType: return "unsupported_type";
    case DecodeError::kBadFlags: return "bad_flags";
    case DecodeError::kLengthMismatch: return "length_mismatch";
    case DecodeError::kBadPayloadSize: return "bad_payload_size";
    case DecodeError::kNonFinite: return "non_finite";
    case DecodeError::kBadQuaternion: return "bad_quaternion";
    case DecodeError::kOutOfRange: return "out_of_range";
    case DecodeError::kCount: break;
  }
  return "unknown";
}

const char* safetyStopName(SafetyStop s) noexcept {
  switch (s) {
    case SafetyStop::kNone: return "none";
    case SafetyStop::kWatchdog: return "watchdog";
    case SafetyStop::kEStop: return "estop";
    case SafetyStop::kWorkspace: return "workspace";
    case SafetyStop::kHandSpeed: return "hand_speed";
    case SafetyStop::kJointSpeed: return "joint_speed";
    case SafetyStop::kContact: return "contact";
  }
  return "unknown";
}

size_t payloadSize(MsgType t) noexcept {
  switch (t) {
    case MsgType::kCommand: return kCommandSize;
    case MsgType::kFtSample: return kFtSampleSize;
    case MsgType::kHeartbeat: return kHeartbeatSize;
    case MsgType::kClockPing: return kClockPingSize;
    case MsgType::kClockPong: return kClockPongSize;
    case MsgType::kVideoFragment: return kVideoFragmentFixedSize;
    case MsgType::kCameraControl: return kCameraControlSize;
    case MsgType::kCameraState: return kCameraStateSize;
    case MsgType::kMotionReport: return kMotionReportSize;
    case MsgType::kArmState: return kArmStateSize;
    case MsgType::kEStop: return kEStopSize;
    case MsgType::kSafetyState: return kSafetyStateSize;
    default: return 0;
  }
}

size_t encode(const Header& h, const Payload& p, std::span<uint8_t> out) noexcept {
  const MsgType type = typeOf(p);
  const auto* video = std::get_if<VideoFragmentMsg>(&p);
  const size_t payload_len = payloadSize(type) + (video != nullptr ? video->data.size() : 0);
  const size_t size = kHeaderSize + payload_len;
  if (out.size() < size || size > kMaxDatagram) return 0;
  Writer w(out.data());
  w.u32(kMagic);
  w.u8(kProtocolVersion);
  w.u8(static_cast<uint8_t>(type));
  w.u16(0);
  w.u32(h.seq);
  w.u16(static_cast<uint16_t>(payload_len));
  w.u16(0);
  w.i64(h.sender_ns);
  if (const auto* c = std::get_if<CommandMsg>(&p)) {
    w.vec3(c->X_base_hand.p);
    w.quat(c->X_base_hand.q);
    w.u32(c->buttons);
    w.u32(c->flags);
  } else if (const auto* f = std::get_if<FtSampleMsg>(&p)) {
    w.u64(f->sample_index);
    w.i64(f->sensed_ns);
    w.vec3(f->w_sensor.force_N);
    w.vec3(f->w_sensor.torque_Nm);
    w.quat(f->R_base_sensor);
    w.u8(f->contact ? 1 : 0);
    w.zeros(7);
  } else if (const auto* hb = std::get_if<HeartbeatMsg>(&p)) {
    w.u8(static_cast<uint8_t>(hb->role));
    w.zeros(3);
    w.u32(hb->last_seq_received);
    w.vec3(hb->X_base_hand.p);
    w.quat(hb->X_base_hand.q);
  } else if (const auto* ping = std::get_if<ClockPingMsg>(&p)) {
    w.u32(ping->ping_id);
    w.u32(0);
    w.i64(ping->t1_ns);
  } else if (const auto* pong = std::get_if<ClockPongMsg>(&p)) {
    w.u32(pong->ping_id);
    w.u32(0);
    w.i64(pong->t1_ns);
    w.i64(pong->t2_ns);
    w.i64(pong->t3_ns);
  } else if (video != nullptr) {
    w.u32(video->frame_id);
    w.u16(video->fragment_index);
    w.u16(video->fragment_count);
    w.i64(video->capture_ns);
    w.u32(video->frame_bytes);
    w.u32(video->offset);
    w.u16(video->width);
    w.u16(video->height);
    w.u8(static_cast<uint8_t>(video->codec));
    w.u8(video->quality);
    w.u16(0);
    w.bytes(video->data);
  } else if (const auto* cc = std::get_if<CameraControlMsg>(&p)) {
    w.u8(static_cast<uint8_t>(cc->op));
    w.u8(cc->on ? 1 : 0);
    w.i16(cc->zoom_steps);
    w.i16(cc->pan_steps);
    w.i16(cc->tilt_steps);
    w.u32(cc->control_id);
    w.u32(0);
    w.f64(cc->pan_rad);
    w.f64(cc->tilt_rad);
    w.f64(cc->hfov_rad);
  } else if (const auto* cs = std::get_if<CameraStateMsg>(&p)) {
    w.f64(cs->pan_rad);
    w.f64(cs->tilt_rad);
    w.f64(cs->hfov_rad);
    w.u32(cs->last_control_id);
    w.u32(cs->frames_sent);
    w.f32(cs->fps);
    w.u16(cs->width);
    w.u16(cs->height);
    w.u8(cs->quality);
    w.u8(cs->follow_hand ? 1 : 0);
    w.zeros(6);
  } else if (const auto* mr = std::get_if<MotionReportMsg>(&p)) {
    w.u8(static_cast<uint8_t>(mr->event));
    w.zeros(3);
    w.u32(mr->motion_id);
    w.u32(mr->command_seq);
    w.u32(mr->replans);
    w.zeros(4);
    w.i64(mr->command_sent_ns);
    w.i64(mr->command_received_ns);
    w.i64(mr->motion_start_ns);
    w.i64(mr->segment_start_ns);
    w.i64(mr->event_ns);
    w.vec3(mr->X_start.p);
    w.quat(mr->X_start.q);
    w.vec3(mr->X_final.p);
    w.quat(mr->X_final.q);
    w.vec3(mr->p_segment_start);
    w.f64(mr->L_mm);
  } else if (const auto* as = std::get_if<ArmStateMsg>(&p)) {
    w.i64(as->sampled_ns);
    w.vec3(as->X_base_hand.p);
    w.quat(as->X_base_hand.q);
    for (int i = 0; i < kArmJoints; ++i) w.f64(as->q[i]);
    w.u32(as->motion_id);
    w.u8(as->moving ? 1 : 0);
    w.zeros(3);
  } else if (const auto* es = std::get_if<EStopMsg>(&p)) {
    w.u8(static_cast<uint8_t>(es->action));
    w.zeros(3);
    w.u32(es->request_id);
  } else if (const auto* ss = std::get_if<SafetyStateMsg>(&p)) {
    w.u8(ss->estop_engaged ? 1 : 0);
    w.u8(static_cast<uint8_t>(ss->last_stop));
    w.u8(ss->resume_guard ? 1 : 0);
    w.zeros(1);
    w.u32(ss->last_estop_id);
    w.u32(ss->stops);
    w.u32(ss->refused);
  }
  return size;
}

DecodeError decode(std::span<const uint8_t> in, Message& out) noexcept {
  // Header: size, identity, version, type, flags, length.
  if (in.size() > kMaxDatagram) return DecodeError::kOversized;
  if (in.size() < kHeaderSize) return DecodeError::kTruncated;
  Reader r(in.data());
  if (r.u32() != kMagic) return DecodeError::kBadMagic;
  if (r.u8() != kProtocolVersion) return DecodeError::kBadVersion;
  const uint8_t type_byte = r.u8();
  const auto type = static_cast<MsgType>(type_byte);
  const bool defined = (type_byte >= 1 && type_byte <= 7) || (type_byte >= 16 && type_byte <= 20);
  if (!defined) return DecodeError::kUnknownType;
  // A type defined for a later version but not carried by this one has no payload size.
  if (payloadSize(type) == 0) return DecodeError::kUnsupportedType;
  const uint16_t flags = r.u16();
  out.header.type = type;
  out.header.seq = r.u32();
  const uint16_t payload_len = r.u16();
  const uint16_t reserved = r.u16();
  out.header.sender_ns = r.i64();
  if (flags != 0 || reserved != 0) return DecodeError::kBadFlags;
  if (payload_len != in.size() - kHeaderSize) return DecodeError::kLengthMismatch;
  if (type == MsgType::kVideoFragment ? payload_len < payloadSize(type)
                                      : payload_len != payloadSize(type)) {
    return DecodeError::kBadPayloadSize;
  }

  // Payload, with value checks per type.
  switch (type) {
    case MsgType::kCommand: {
      CommandMsg c;
      c.X_base_hand.p = r.vec3();
      c.X_base_hand.q = r.quat();
      c.buttons = r.u32();
      c.flags = r.u32();
      if ((c.flags & ~kCommandReportResult) != 0) return DecodeError::kBadFlags;
      if (const DecodeError e = checkPose(c.X_base_hand); e != DecodeError::kOk) return e;
      out.payload = c;
      return DecodeError::kOk;
    }
    case MsgType::kFtSample: {
      FtSampleMsg f;
      f.sample_index = r.u64();
      f.sensed_ns = r.i64();
      f.w_sensor.force_N = r.vec3();
      f.w_sensor.torque_Nm = r.vec3();
      f.R_base_sensor = r.quat();
      const uint8_t contact = r.u8();
      if (!r.zeros(7)) return DecodeError::kBadFlags;
      if (!f.w_sensor.force_N.allFinite() || !f.w_sensor.torque_Nm.allFinite() ||
          !f.R_base_sensor.coeffs().allFinite()) {
        return DecodeError::kNonFinite;
      }
      if (!unitQuat(f.R_base_sensor)) return DecodeError::kBadQuaternion;
      if (contact > 1) return DecodeError::kOutOfRange;
      f.contact = contact == 1;
      out.payload = f;
      return DecodeError::kOk;
    }
    case MsgType::kHeartbeat: {
      HeartbeatMsg hb;
      const uint8_t role = r.u8();
      if (role != static_cast<uint8_t>(Role::kMaster) &&
          role != static_cast<uint8_t>(Role::kSlave)) {
        return DecodeError::kOutOfRange;
      }
      hb.role = static_cast<Role>(role);
      if (!r.zeros(3)) return DecodeError::kBadFlags;
      hb.last_seq_received = r.u32();
      hb.X_base_hand.p = r.vec3();
      hb.X_base_hand.q = r.quat();
      if (const DecodeError e = checkPose(hb.X_base_hand); e != DecodeError::kOk) return e;
      out.payload = hb;
      return DecodeError::kOk;
    }
    case MsgType::kClockPing: {
      ClockPingMsg p;
      p.ping_id = r.u32();
      if (!r.zeros(4)) return DecodeError::kBadFlags;
      p.t1_ns = r.i64();
      out.payload = p;
      return DecodeError::kOk;
    }
    case MsgType::kClockPong: {
      ClockPongMsg p;
      p.ping_id = r.u32();
      if (!r.zeros(4)) return DecodeError::kBadFlags;
      p.t1_ns = r.i64();
      p.t2_ns = r.i64();
      p.t3_ns = r.i64();
      if (p.t3_ns < p.t2_ns) return DecodeError::kOutOfRange;
      out.payload = p;
      return DecodeError::kOk;
    }
    case MsgType::kVideoFragment: {
      VideoFragmentMsg v;
      v.frame_id = r.u32();
      v.fragment_index = r.u16();
      v.fragment_count = r.u16();
      v.capture_ns = r.i64();
      v.frame_bytes = r.u32();
      v.offset = r.u32();
      v.width = r.u16();
      v.height = r.u16();
      const uint8_t codec = r.u8();
      v.quality = r.u8();
      if (r.u16() != 0) return DecodeError::kBadFlags;
      v.data = std::span<const uint8_t>(r.here(), payload_len - kVideoFragmentFixedSize);
      if (v.fragment_count == 0 || v.fragment_index >= v.fragment_count) {
        return DecodeError::kOutOfRange;
      }
      if (v.frame_bytes > kMaxFrameBytes) return DecodeError::kOutOfRange;
      // 64-bit sum: offset and size cannot wrap.
      if (uint64_t{v.offset} + v.data.size() > v.frame_bytes) return DecodeError::kOutOfRange;
      if (v.width == 0 || v.height == 0) return DecodeError::kOutOfRange;
      if (codec != static_cast<uint8_t>(VideoCodec::kJpeg)) return DecodeError::kOutOfRange;
      v.codec = static_cast<VideoCodec>(codec);
      out.payload = v;
      return DecodeError::kOk;
    }
    case MsgType::kCameraControl: {
      CameraControlMsg c;
      const uint8_t op = r.u8();
      const uint8_t on = r.u8();
      c.zoom_steps = r.i16();
      c.pan_steps = r.i16();
      c.tilt_steps = r.i16();
      c.control_id = r.u32();
      if (!r.zeros(4)) return DecodeError::kBadFlags;
      c.pan_rad = r.f64();
      c.tilt_rad = r.f64();
      c.hfov_rad = r.f64();
      if (!std::isfinite(c.pan_rad) || !std::isfinite(c.tilt_rad) || !std::isfinite(c.hfov_rad)) {
        return DecodeError::kNonFinite;
      }
      // Unknown ops are rejected before the cast, so a decoded op is always a declared one.
      if (op < static_cast<uint8_t>(CameraOp::kZoomSteps) ||
          op > static_cast<uint8_t>(CameraOp::kSetZoom)) {
        return DecodeError::kOutOfRange;
      }
      c.op = static_cast<CameraOp>(op);
      if (const DecodeError e = checkCameraControl(c, on); e != DecodeError::kOk) return e;
      c.on = on == 1;
      out.payload = c;
      return DecodeError::kOk;
    }
    case MsgType::kCameraState: {
      CameraStateMsg s;
      s.pan_rad = r.f64();
      s.tilt_rad = r.f64();
      s.hfov_rad = r.f64();
      s.last_control_id = r.u32();
      s.frames_sent = r.u32();
      s.fps = r.f32();
      s.width = r.u16();
      s.height = r.u16();
      s.quality = r.u8();
      const uint8_t follow = r.u8();
      if (!r.zeros(6)) return DecodeError::kBadFlags;
      if (!std::isfinite(s.pan_rad) || !std::isfinite(s.tilt_rad) || !std::isfinite(s.hfov_rad) ||
          !std::isfinite(s.fps)) {
        return DecodeError::kNonFinite;
      }
      if (std::abs(s.pan_rad) > kPi || std::abs(s.tilt_rad) > kPi / 2) {
        return DecodeError::kOutOfRange;
      }
      if (!(s.hfov_rad > 0.0 && s.hfov_rad < kPi)) return DecodeError::kOutOfRange;
      if (!(s.fps > 0.0f && s.fps <= kMaxCameraFps)) return DecodeError::kOutOfRange;
      if (s.width == 0 || s.height == 0) return DecodeError::kOutOfRange;
      if (s.quality < kMinJpegQuality || s.quality > kMaxJpegQuality) {
        return DecodeError::kOutOfRange;
      }
      if (follow > 1) return DecodeError::kOutOfRange;
      s.follow_hand = follow == 1;
      out.payload = s;
      return DecodeError::kOk;
    }
    case MsgType::kMotionReport: {
      MotionReportMsg mr;
      const uint8_t event = r.u8();
      bool reserved_zero = r.zeros(3);
      mr.motion_id = r.u32();
      mr.command_seq = r.u32();
      mr.replans = r.u32();
      reserved_zero = r.zeros(4) && reserved_zero;
      mr.command_sent_ns = r.i64();
      mr.command_received_ns = r.i64();
      mr.motion_start_ns = r.i64();
      mr.segment_start_ns = r.i64();
      mr.event_ns = r.i64();
      mr.X_start.p = r.vec3();
      mr.X_start.q = r.quat();
      mr.X_final.p = r.vec3();
      mr.X_final.q = r.quat();
      mr.p_segment_start = r.vec3();
      mr.L_mm = r.f64();
      if (!reserved_zero) return DecodeError::kBadFlags;
      // Unknown events are rejected before the cast, so a decoded event is always a declared one.
      if (event < static_cast<uint8_t>(MotionEvent::kStarted) ||
          event > static_cast<uint8_t>(MotionEvent::kRefused)) {
        return DecodeError::kOutOfRange;
      }
      mr.event = static_cast<MotionEvent>(event);
      if (const DecodeError e = checkMotionReport(mr); e != DecodeError::kOk) return e;
      out.payload = mr;
      return DecodeError::kOk;
    }
    case MsgType::kArmState: {
      ArmStateMsg as;
      as.sampled_ns = r.i64();
      as.X_base_hand.p = r.vec3();
      as.X_base_hand.q = r.quat();
      for (int i = 0; i < kArmJoints; ++i) as.q[i] = r.f64();
      as.motion_id = r.u32();
      const uint8_t moving = r.u8();
      if (!r.zeros(3)) return DecodeError::kBadFlags;
      if (const DecodeError e = checkArmState(as); e != DecodeError::kOk) return e;
      if (moving > 1) return DecodeError::kOutOfRange;
      as.moving = moving == 1;
      out.payload = as;
      return DecodeError::kOk;
    }
    case MsgType::kEStop: {
      EStopMsg es;
      const uint8_t action = r.u8();
      if (!r.zeros(3)) return DecodeError::kBadFlags;
      es.request_id = r.u32();
      // Unknown actions are rejected before the cast, so a decoded action is always a declared one.
      if (action < static_cast<uint8_t>(EStopAction::kEngage) ||
          action > static_cast<uint8_t>(EStopAction::kClear)) {
        return DecodeError::kOutOfRange;
      }
      es.action = static_cast<EStopAction>(action);
      out.payload = es;
      return DecodeError::kOk;
    }
    case MsgType::kSafetyState: {
      SafetyStateMsg ss;
      const uint8_t engaged = r.u8();
      const uint8_t last_stop = r.u8();
      const uint8_t guard = r.u8();
      if (!r.zeros(1)) return DecodeError::kBadFlags;
      ss.last_estop_id = r.u32();
      ss.stops = r.u32();
      ss.refused = r.u32();
      if (engaged > 1 || guard > 1 || last_stop > static_cast<uint8_t>(SafetyStop::kContact)) {
        return DecodeError::kOutOfRange;
      }
      ss.estop_engaged = engaged == 1;
      ss.resume_guard = guard == 1;
      ss.last_stop = static_cast<SafetyStop>(last_stop);
      out.payload = ss;
      return DecodeError::kOk;
    }
    default: return DecodeError::kUnsupportedType;
  }
}

uint64_t RejectCounters::total() const noexcept {
  uint64_t t = 0;
  for (size_t i = 1; i < counts_.size(); ++i) t += counts_[i].load(std::memory_order_relaxed);
  return t;
}

}  // namespace tele::net
