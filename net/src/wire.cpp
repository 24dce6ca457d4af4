#include "tele/net/wire.hpp"

#include <cmath>
#include <cstdlib>
#include <numbers>

#include "tele/net/wire_codec.hpp"

namespace tele::net {

namespace {

using Protocol = codec::MessageSet<Payload>;
static_assert(kVideoFragmentFixedSize == 4 + 2 + 2 + 8 + 4 + 4 + 2 + 2 + 1 + 1 + 2);
constexpr double kPi = std::numbers::pi;
constexpr uint8_t kMinJpegQuality = 1;
constexpr uint8_t kMaxJpegQuality = 100;

}  // namespace

DecodeError CommandMsg::check() const noexcept {
  return (flags & ~kCommandReportResult) != 0 ? DecodeError::kBadFlags : DecodeError::kOk;
}

DecodeError ClockPongMsg::check() const noexcept {
  return t3_ns < t2_ns ? DecodeError::kOutOfRange : DecodeError::kOk;
}

DecodeError VideoFragmentMsg::check() const noexcept {
  if (fragment_count == 0 || fragment_index >= fragment_count) return DecodeError::kOutOfRange;
  if (frame_bytes > kMaxFrameBytes) return DecodeError::kOutOfRange;
  // 64-bit sum: offset and size cannot wrap.
  if (uint64_t{offset} + data.size() > frame_bytes) return DecodeError::kOutOfRange;
  if (width == 0 || height == 0) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

// The fields the op uses within their ranges; the others zero: a nonzero one is a bug or an
// attempt to smuggle data.
DecodeError CameraControlMsg::check() const noexcept {
  const bool zoom = op == CameraOp::kZoomSteps;
  const bool steps = op == CameraOp::kPanTiltSteps;
  const bool set_pan_tilt = op == CameraOp::kSetPanTilt;
  const bool set_zoom = op == CameraOp::kSetZoom;
  if ((!zoom && zoom_steps != 0) || (!steps && (pan_steps != 0 || tilt_steps != 0)) ||
      (!set_pan_tilt && (pan_rad != 0.0 || tilt_rad != 0.0)) || (!set_zoom && hfov_rad != 0.0) ||
      (op != CameraOp::kFollowHand && on)) {
    return DecodeError::kOutOfRange;
  }
  // int, not int16_t, arithmetic: -(-32768) does not wrap.
  const auto within = [](int16_t v, int16_t limit) { return std::abs(int{v}) <= limit; };
  if (!within(zoom_steps, kMaxCameraZoomSteps) || !within(pan_steps, kMaxCameraPanTiltSteps) ||
      !within(tilt_steps, kMaxCameraPanTiltSteps)) {
    return DecodeError::kOutOfRange;
  }
  if (std::abs(pan_rad) > kPi || std::abs(tilt_rad) > kPi / 2) return DecodeError::kOutOfRange;
  if (set_zoom && !(hfov_rad > 0.0 && hfov_rad < kPi)) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

DecodeError CameraStateMsg::check() const noexcept {
  if (std::abs(pan_rad) > kPi || std::abs(tilt_rad) > kPi / 2) return DecodeError::kOutOfRange;
  if (!(hfov_rad > 0.0 && hfov_rad < kPi)) return DecodeError::kOutOfRange;
  if (!(fps > 0.0f && fps <= kMaxCameraFps)) return DecodeError::kOutOfRange;
  if (width == 0 || height == 0) return DecodeError::kOutOfRange;
  if (quality < kMinJpegQuality || quality > kMaxJpegQuality) return DecodeError::kOutOfRange;
  return DecodeError::kOk;
}

DecodeError MotionReportMsg::check() const noexcept {
  return L_mm >= 0.0 && L_mm <= kMaxMotionDistance_mm ? DecodeError::kOk : DecodeError::kOutOfRange;
}

DecodeError ArmStateMsg::check() const noexcept {
  return q.allFinite() && q.cwiseAbs().maxCoeff() > kMaxJointAngle_rad ? DecodeError::kOutOfRange
                                                                       : DecodeError::kOk;
}

DecodeError EnergyMsg::check() const noexcept {
  const auto ok = [](double e) { return e >= 0.0 && e <= kMaxPortEnergy_J; };
  return ok(in_J) && ok(out_J) ? DecodeError::kOk : DecodeError::kOutOfRange;
}

DecodeError ModelUpdateMsg::check() const noexcept {
  if (std::abs(normal.norm() - 1.0) > kUnitQuatTolerance) return DecodeError::kOutOfRange;
  if (point.norm() > kMaxModelOffset_m) return DecodeError::kOutOfRange;
  if (!(stiffness_N_per_m >= 0.0 && stiffness_N_per_m <= kMaxModelStiffness_N_per_m)) {
    return DecodeError::kOutOfRange;
  }
  if (!(damping_Ns_per_m >= 0.0 && damping_Ns_per_m <= kMaxModelDamping_Ns_per_m)) {
    return DecodeError::kOutOfRange;
  }
  if (!(confidence >= 0.0 && confidence <= 1.0) || !(force_N >= 0.0)) {
    return DecodeError::kOutOfRange;
  }
  return DecodeError::kOk;
}

MsgType typeOf(const Payload& p) noexcept {
  return Protocol::typeOf(p);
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
    case SafetyStop::kDevice: return "device";
  }
  return "unknown";
}

size_t payloadSize(MsgType t) noexcept {
  return Protocol::payloadSize(t);
}

size_t encode(const Header& h, const Payload& p, std::span<uint8_t> out) noexcept {
  return Protocol::encode(h, p, out);
}

DecodeError decode(std::span<const uint8_t> in, Message& out) noexcept {
  return Protocol::decode(in, out.header, out.payload);
}

uint64_t RejectCounters::total() const noexcept {
  uint64_t t = 0;
  for (size_t i = 1; i < counts_.size(); ++i) t += counts_[i].load(std::memory_order_relaxed);
  return t;
}

}  // namespace tele::net
