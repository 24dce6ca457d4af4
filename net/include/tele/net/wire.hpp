// The tele wire protocol, version 1: explicit little-endian binary messages in UDP datagrams.
//
// Every datagram is one message: a 24-byte header, then a payload whose size is fixed per type,
// except kVideoFragment: a fixed 32-byte fragment header followed by the fragment's bytes. On a
// secured link each datagram travels sealed inside the security layer's (secure_session.hpp).
// Reserved bytes are written as zero and rejected (kBadFlags) when they are not.
//
//   offset size  field
//        0    4  magic 'T','E','L','E'
//        4    1  protocol version (1)
//        5    1  message type (MsgType)
//        6    2  flags (0 in version 1)
//        8    4  sequence number, per sender and channel
//       12    2  payload length in bytes
//       14    2  reserved (0)
//       16    8  sender timestamp: ns on the sender's monotonic clock
//       24       payload
//
// Poses are a position (3 float64: x, y, z in m) then a quaternion (4 float64: w, x, y, z) that
// must be of unit norm (within 1e-3, else kBadQuaternion); positions farther than
// kMaxCommandRange_m from the base are rejected (kOutOfRange). float64 fields must be finite
// (kNonFinite). Integers are unsigned unless marked int16 or int64 (two's complement);
// timestamps are int64 ns.
//
// kCommand payload (64 bytes, master -> slave):
//
//   offset size  field
//        0   56  hand target pose in the robot base frame
//       56    4  buttons (tele::ButtonBits)
//       60    4  flags (kCommandReportResult; undefined bits rejected as kBadFlags)
//
// kFtSample payload (104 bytes, slave -> master):
//
//   offset size  field
//        0    8  sample index
//        8    8  sensing time, int64: ns on the slave's clock
//       16   24  force, N, sensor frame
//       40   24  torque, N m, sensor frame
//       64   32  orientation of the sensor in the base frame (unit quaternion)
//       96    1  contact (0 or 1)
//       97    7  reserved (0)
//
// kHeartbeat payload (64 bytes, both ways):
//
//   offset size  field
//        0    1  role (Role, 1..2)
//        1    3  reserved (0)
//        4    4  last sequence number received
//        8   56  hand pose (slave: current; master: current target)
//
// kClockPing payload (16 bytes): ping id u32, 4 reserved (0), t1 int64.
// kClockPong payload (32 bytes): ping id u32, 4 reserved (0), t1, t2, t3 int64 (t3 >= t2).
//
// kEStop payload (8 bytes, master -> slave, on the control socket): engages or clears the
// slave's latched emergency stop. Engaged, the slave holds the arm and refuses every command
// until a clear arrives; a clear older (header sender timestamp) than the newest engage of the
// same master is ignored, so that a delayed clear cannot release a newer stop. The master
// repeats its request with its heartbeats until the slave's kSafetyState agrees:
//
//   offset size  field
//        0    1  action (EStopAction, 1..2)
//        1    3  reserved (0)
//        4    4  request id (any value; echoed as kSafetyState's last e-stop request)
//
// kSafetyState payload (16 bytes, slave -> master, on the control socket): the slave's safety
// state, sent with every heartbeat and at once when the e-stop changes:
//
//   offset size  field
//        0    1  e-stop engaged (0 or 1)
//        1    1  last stop (SafetyStop, 0..6): why the slave last held the arm
//        2    1  resume guard (0 or 1): the watchdog held the arm, and the slave obeys only a
//                target near the held hand until one is obeyed (the master re-anchors to it)
//        3    1  reserved (0)
//        4    4  request id of the last kEStop applied (0: none yet)
//        8    4  stops: times the slave held the arm for safety (every reason; wraps)
//       12    4  refused: commands refused for safety (e-stop, workspace, contact; wraps)
//
// kVideoFragment payload (a slice of one encoded camera frame, slave -> master, on its own
// socket; see video_fragmenter.hpp and frame_reassembly.hpp):
//
//   offset size  field
//        0    4  frame id
//        4    2  fragment index (< fragment count)
//        6    2  fragment count (>= 1)
//        8    8  capture time: ns on the slave's clock
//       16    4  frame bytes: size of the whole encoded frame (<= kMaxFrameBytes)
//       20    4  offset of this fragment's bytes in the frame
//       24    2  width (px, > 0)
//       26    2  height (px, > 0)
//       28    1  codec (VideoCodec; 1 = JPEG)
//       29    1  quality (encoder setting, 0..255, not checked)
//       30    2  reserved (0)
//       32       fragment bytes, to the end of the datagram (offset + size <= frame bytes)
//
// kCameraControl payload (40 bytes, master -> slave, on the control socket). Fields the op does
// not use must be zero; doubles must be finite:
//
//   offset size  field
//        0    1  op (CameraOp, 1..5)
//        1    1  on (0 or 1; kFollowHand)
//        2    2  zoom steps, int16 (kZoomSteps; |v| <= kMaxCameraZoomSteps)
//        4    2  pan steps, int16 (kPanTiltSteps; |v| <= kMaxCameraPanTiltSteps)
//        6    2  tilt steps, int16 (kPanTiltSteps; |v| <= kMaxCameraPanTiltSteps)
//        8    4  control id
//       12    4  reserved (0)
//       16    8  pan, rad (kSetPanTilt; |v| <= pi)
//       24    8  tilt, rad (kSetPanTilt; |v| <= pi/2)
//       32    8  horizontal field of view, rad (kSetZoom; 0 < v < pi)
//
// kCameraState payload (48 bytes, slave -> master, on the control socket):
//
//   offset size  field
//        0    8  pan, rad (|v| <= pi)
//        8    8  tilt, rad (|v| <= pi/2)
//       16    8  horizontal field of view, rad (0 < v < pi)
//       24    4  last control id applied
//       28    4  frames sent
//       32    4  frame rate, float32 (frames/s, 0 < v <= kMaxCameraFps)
//       36    2  width (px, > 0)
//       38    2  height (px, > 0)
//       40    1  JPEG quality (1..100)
//       41    1  follow hand (0 or 1)
//       42    6  reserved (0)
//
// kMotionReport payload (204 bytes, slave -> master, on the control socket). Times are int64 ns
// on the slave's clock except the command's send time, which is on the master's:
//
//   offset size  field
//        0    1  event (MotionEvent, 1..5)
//        1    3  reserved (0)
//        4    4  motion id
//        8    4  command seq (header seq of the command the event is about)
//       12    4  replans (commands accepted in this motion so far)
//       16    4  reserved (0)
//       20    8  command sent, int64: that command's header sender timestamp (master clock)
//       28    8  command received, int64 (slave clock)
//       36    8  motion start, int64: the motion's first command applied (slave clock)
//       44    8  segment start, int64: the latest (re)plan applied (slave clock)
//       52    8  event time, int64 (slave clock)
//       60   56  hand pose when the motion started
//      116   56  hand pose at the event
//      172   24  hand position at the latest (re)plan, m (within kMaxCommandRange_m)
//      196    8  L, mm: distance of the latest (re)plan (0 <= v <= kMaxMotionDistance_mm)
//
// kArmState payload (120 bytes, slave -> master, on the control socket):
//
//   offset size  field
//        0    8  sampled, int64: ns on the slave's clock, the control tick the state is from
//        8   56  hand pose
//       64   48  joint angles, 6 float64, rad (|v| <= kMaxJointAngle_rad)
//      112    4  motion id (of the current or the last motion)
//      116    1  moving (0 or 1)
//      117    3  reserved (0)
//
// Decoding is hostile-input safe: every read is bounds-checked, and each rejected datagram gets
// one DecodeError reason, which receivers count (RejectCounters) and report in their metrics.
//
//   uint8_t buf[kMaxDatagram];
//   size_t n = encode(header, command, buf);            // real-time safe
//   Message m; DecodeError e = decode({buf, n}, m);     // real-time safe
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <span>
#include <variant>

#include "tele/core/types.hpp"

namespace tele::net {

inline constexpr uint32_t kMagic = 0x454C4554;  // "TELE" in little-endian byte order
inline constexpr uint8_t kProtocolVersion = 1;
inline constexpr size_t kHeaderSize = 24;
// Largest datagram on the network: an Ethernet MTU minus IPv4 and UDP headers.
inline constexpr size_t kMaxLinkDatagram = 1472;
// Largest tele datagram we send or accept: room is left for the 40 bytes the security layer
// adds around it (secure_session.hpp).
inline constexpr size_t kMaxDatagram = kMaxLinkDatagram - 40;
// Largest hand position accepted in a command (m from the base); beyond is an attack or a bug.
inline constexpr double kMaxCommandRange_m = 5.0;
// Size of the fixed part of a kVideoFragment payload; the fragment's bytes follow it.
inline constexpr size_t kVideoFragmentFixedSize = 32;
// Most frame bytes one kVideoFragment datagram can carry (1376).
inline constexpr size_t kMaxVideoFragmentData =
    kMaxDatagram - kHeaderSize - kVideoFragmentFixedSize;
// Largest encoded video frame the protocol describes (16 MiB); larger frame_bytes are rejected.
inline constexpr uint32_t kMaxFrameBytes = 16u << 20;
// Payload sizes of the camera messages (bytes).
inline constexpr size_t kCameraControlSize = 40;
inline constexpr size_t kCameraStateSize = 48;
// Largest |zoom_steps| in one CameraControlMsg.
inline constexpr int16_t kMaxCameraZoomSteps = 100;
// Largest |pan_steps| and |tilt_steps| in one CameraControlMsg.
inline constexpr int16_t kMaxCameraPanTiltSteps = 1000;
// Highest frame rate a CameraStateMsg may report (frames/s).
inline constexpr float kMaxCameraFps = 1000.0f;
// Payload sizes of the synchronisation messages (bytes).
inline constexpr size_t kMotionReportSize = 204;
inline constexpr size_t kArmStateSize = 120;
// Payload sizes of the safety messages (bytes).
inline constexpr size_t kEStopSize = 8;
inline constexpr size_t kSafetyStateSize = 16;
// Longest (re)plan distance a MotionReportMsg may report (mm); far beyond any arm's reach.
inline constexpr double kMaxMotionDistance_mm = 1e4;
// Largest |joint angle| an ArmStateMsg may report (rad): two turns either way.
inline constexpr double kMaxJointAngle_rad = 4.0 * std::numbers::pi;

enum class MsgType : uint8_t {
  kCommand = 1,         // master -> slave: hand target and buttons
  kFtSample = 2,        // slave -> master: one force-torque sample, stamped at sensing time
  kHeartbeat = 3,       // both ways: liveness and role
  kClockPing = 4,       // master -> slave: clock-sync request (t1)
  kClockPong = 5,       // slave -> master: clock-sync reply (t1, t2, t3)
  kEStop = 6,           // master -> slave: engage or clear the latched emergency stop
  kSafetyState = 7,     // slave -> master: e-stop state, the last safety stop, counts
  kVideoFragment = 16,  // slave -> master: a slice of one encoded camera frame
  kCameraControl = 17,  // master -> slave: one camera control (zoom, pan/tilt, follow-hand)
  kCameraState = 18,    // slave -> master: what the camera is doing now
  kMotionReport = 19,   // slave -> master: a motion started, completed or stopped, or a refusal
  kArmState = 20,       // slave -> master: the arm's pose now, for the display synchronisation
};

enum class Role : uint8_t { kMaster = 1, kSlave = 2 };

struct Header {
  MsgType type = MsgType::kHeartbeat;
  uint32_t seq = 0;
  int64_t sender_ns = 0;
};

// CommandMsg::flags bit: the sender waits for this command's outcome: the slave reports
// kUnchanged or kRefused too, not only motions.
inline constexpr uint32_t kCommandReportResult = 1u << 0;

struct CommandMsg {
  Pose X_base_hand;      // hand target in the robot base frame
  uint32_t buttons = 0;  // tele::ButtonBits
  uint32_t flags = 0;    // kCommandReportResult; other bits are rejected (kBadFlags)
};

struct FtSampleMsg {
  uint64_t sample_index = 0;  // contiguous from the slave's first sample
  int64_t sensed_ns = 0;      // slave clock, the moment the sensor was read
  Wrench w_sensor;            // sensor frame
  Quat R_base_sensor = Quat::Identity();
  bool contact = false;
};

struct HeartbeatMsg {
  Role role = Role::kMaster;
  uint32_t last_seq_received = 0;
  Pose X_base_hand;  // slave: the hand's current pose; master: its current hand target
};

struct ClockPingMsg {
  uint32_t ping_id = 0;
  int64_t t1_ns = 0;  // master clock, when sent
};

struct ClockPongMsg {
  uint32_t ping_id = 0;
  int64_t t1_ns = 0;  // echoed from the ping
  int64_t t2_ns = 0;  // slave clock, ping received
  int64_t t3_ns = 0;  // slave clock, pong sent
};

enum class VideoCodec : uint8_t { kJpeg = 1 };

// One fragment of an encoded video frame. `data` is not owned: encode() copies it into the
// datagram; decode() points it into the datagram it decoded (valid as long as those bytes are).
struct VideoFragmentMsg {
  uint32_t frame_id = 0;
  uint16_t fragment_index = 0;  // 0 .. fragment_count - 1
  uint16_t fragment_count = 1;
  int64_t capture_ns = 0;    // slave clock, when the frame was captured
  uint32_t frame_bytes = 0;  // size of the whole encoded frame
  uint32_t offset = 0;       // where `data` goes in the frame
  uint16_t width = 0;        // px
  uint16_t height = 0;       // px
  VideoCodec codec = VideoCodec::kJpeg;
  uint8_t quality = 0;  // encoder quality setting, carried as is
  std::span<const uint8_t> data;
};

enum class CameraOp : uint8_t {
  kZoomSteps = 1,     // zoom by zoom_steps (> 0: in)
  kPanTiltSteps = 2,  // pan by pan_steps (> 0: left) and tilt by tilt_steps (> 0: up)
  kSetPanTilt = 3,    // turn to pan_rad, tilt_rad from the home direction
  kFollowHand = 4,    // follow-hand mode on or off
  kSetZoom = 5,       // set the horizontal field of view to hfov_rad
};

// One camera control, master -> slave. Only the fields of `op` are meaningful; the others must be
// zero (the decoder rejects a message that sets them, as kOutOfRange). Angles as in
// tele::CameraState: from the camera's home direction, pan > 0 to the left, tilt > 0 up.
struct CameraControlMsg {
  CameraOp op = CameraOp::kZoomSteps;
  int16_t zoom_steps = 0;   // kZoomSteps: > 0 zooms in (|v| <= kMaxCameraZoomSteps)
  int16_t pan_steps = 0;    // kPanTiltSteps: > 0 pans left (|v| <= kMaxCameraPanTiltSteps)
  int16_t tilt_steps = 0;   // kPanTiltSteps: > 0 tilts up (|v| <= kMaxCameraPanTiltSteps)
  double pan_rad = 0.0;     // kSetPanTilt: absolute (rad, |v| <= pi)
  double tilt_rad = 0.0;    // kSetPanTilt: absolute (rad, |v| <= pi/2)
  double hfov_rad = 0.0;    // kSetZoom: horizontal field of view (rad, 0 < v < pi)
  bool on = false;          // kFollowHand: true turns follow-hand on
  uint32_t control_id = 0;  // any value; echoed as CameraStateMsg::last_control_id once applied
};

// What the slave's camera is doing now, slave -> master.
struct CameraStateMsg {
  double pan_rad = 0.0;   // from the home direction, > 0 left (rad, |v| <= pi)
  double tilt_rad = 0.0;  // from the home direction, > 0 up (rad, |v| <= pi/2)
  double hfov_rad = 0.0;  // horizontal field of view (rad, 0 < v < pi)
  bool follow_hand = false;
  uint32_t last_control_id = 0;  // control_id of the newest CameraControlMsg applied
  uint16_t width = 0;            // px, > 0
  uint16_t height = 0;           // px, > 0
  float fps = 0.0f;              // configured frame rate (frames/s, 0 < v <= kMaxCameraFps)
  uint8_t quality = 0;           // JPEG quality, 1..100
  uint32_t frames_sent = 0;      // frames sent since the camera started (wraps)
};

// What a MotionReportMsg reports about the arm's motion.
enum class MotionEvent : uint8_t {
  kStarted = 1,    // a motion from rest began (the command that started it)
  kCompleted = 2,  // the arm came to rest at its target (the command whose plan completed)
  kStopped = 3,    // the arm came to rest short of its target (held, or the path left its reach)
  kUnchanged = 4,  // a reporting command asked for the pose the arm already had: nothing to do
  kRefused = 5,    // a reporting command was refused (unreachable or invalid): the arm did not move
};

// One event of a commanded motion, slave -> master: the master times the real arm with it (the
// motion-time model Fro(L)) and holds its VR arm in step. Poses are the hand in the robot base
// frame; times marked slave clock are ns on the slave's monotonic clock.
struct MotionReportMsg {
  MotionEvent event = MotionEvent::kStarted;
  uint32_t motion_id = 0;           // slave's motion counter (increments per motion from rest)
  uint32_t command_seq = 0;         // header seq of the command the event is about
  uint32_t replans = 0;             // commands accepted in this motion so far (>= 1 once started)
  int64_t command_sent_ns = 0;      // that command's header sender_ns (master clock)
  int64_t command_received_ns = 0;  // slave clock: when the slave received it
  int64_t motion_start_ns = 0;      // slave clock: the motion's first command applied
  int64_t segment_start_ns = 0;     // slave clock: the latest (re)plan applied
  int64_t event_ns = 0;             // slave clock: when the event happened
  Pose X_start;                     // hand pose when the motion started
  Pose X_final;                     // hand pose at the event (completed: where it came to rest)
  Vec3 p_segment_start = Vec3::Zero();  // hand position at the latest (re)plan (m)
  double L_mm = 0.0;  // distance of the latest (re)plan: |target - p_segment_start| (mm)
};

// The arm's state at one control tick, slave -> master, sent periodically: the master draws the
// real arm from it and measures the discrepancy between the VR arm and the real one.
struct ArmStateMsg {
  int64_t sampled_ns = 0;               // slave clock: the control tick the state is from
  Pose X_base_hand;                     // hand pose
  JointVector q = JointVector::Zero();  // joint angles (rad)
  uint32_t motion_id = 0;               // the current motion, or the last one when at rest
  bool moving = false;
};

// What a kEStop asks of the slave.
enum class EStopAction : uint8_t {
  kEngage = 1,  // hold the arm and refuse every command until cleared (latched)
  kClear = 2,   // release the latch: commands are obeyed again
};

// Engage or clear the slave's e-stop, master -> slave.
struct EStopMsg {
  EStopAction action = EStopAction::kEngage;
  uint32_t request_id = 0;  // any value; echoed as SafetyStateMsg::last_estop_id once applied
};

// Why the slave last held the arm for safety (SafetyStateMsg::last_stop).
enum class SafetyStop : uint8_t {
  kNone = 0,
  kWatchdog = 1,    // nothing valid from the master for safety.link_timeout_ms
  kEStop = 2,       // the e-stop was engaged
  kWorkspace = 3,   // the hand was found outside the workspace box
  kHandSpeed = 4,   // the hand moved faster than safety.max_hand_speed_m_per_s
  kJointSpeed = 5,  // a joint moved faster than safety.max_joint_speed_rad_per_s
  kContact = 6,     // the contact force passed safety.contact_stop_N
};

// The slave's safety state, slave -> master.
struct SafetyStateMsg {
  bool estop_engaged = false;
  SafetyStop last_stop = SafetyStop::kNone;
  uint32_t last_estop_id = 0;  // request id of the newest EStopMsg applied (0: none)
  uint32_t stops = 0;          // times the arm was held for safety, every reason (wraps)
  uint32_t refused = 0;        // commands refused for safety (wraps)
  bool resume_guard = false;   // after a watchdog stop: only a target near the held hand
};

// Stable snake_case name of a safety stop reason, as used in metrics ("none", "watchdog",
// "estop", "workspace", "hand_speed", "joint_speed", "contact"). Real-time safe.
const char* safetyStopName(SafetyStop s) noexcept;

// New alternatives are appended, so that the index of each existing one stays.
using Payload = std::variant<CommandMsg, FtSampleMsg, HeartbeatMsg, ClockPingMsg, ClockPongMsg,
                             VideoFragmentMsg, CameraControlMsg, CameraStateMsg, MotionReportMsg,
                             ArmStateMsg, EStopMsg, SafetyStateMsg>;

struct Message {
  Header header;
  Payload payload;
};

enum class DecodeError : uint8_t {
  kOk = 0,
  kTruncated,        // shorter than the header
  kOversized,        // longer than kMaxDatagram
  kBadMagic,         // not a tele datagram (foreign traffic)
  kBadVersion,       // another protocol version
  kUnknownType,      // type byte not defined
  kUnsupportedType,  // defined type this version does not carry
  kBadFlags,         // flags or reserved bits set
  kLengthMismatch,   // payload length field differs from the datagram's size
  kBadPayloadSize,   // payload length wrong for the type
  kNonFinite,        // NaN or infinity in a numeric field
  kBadQuaternion,    // orientation not a unit quaternion
  kOutOfRange,       // a field outside its valid range
  kCount
};

inline constexpr size_t kDecodeErrorCount = static_cast<size_t>(DecodeError::kCount);

// Stable snake_case name of a reason, as used in metrics ("truncated", "bad_magic", ...).
const char* decodeErrorName(DecodeError e) noexcept;

// Decodes one datagram into `out`. Never reads outside `in`. A decoded VideoFragmentMsg's data
// points into `in`. Real-time safe.
[[nodiscard]] DecodeError decode(std::span<const uint8_t> in, Message& out) noexcept;

// The message type that carries `p`.
MsgType typeOf(const Payload& p) noexcept;

// Encodes one message into `out` (at least kHeaderSize + payload bytes, for a VideoFragmentMsg
// the fixed part plus its data, which is copied and must not overlap `out`); returns the size
// written, or 0 when `out` is too small or the datagram would exceed kMaxDatagram. Field values
// are not checked (a bad VideoFragmentMsg or CameraControlMsg encodes but will not decode). The
// type written is typeOf(p); h.type is not used. Real-time safe.
size_t encode(const Header& h, const Payload& p, std::span<uint8_t> out) noexcept;

// Payload size of each type, 0 for types version 1 does not carry (none at present). For
// kVideoFragment it is the fixed part (kVideoFragmentFixedSize): decode() requires payload length
// >= it (and, as for every type, == datagram size - kHeaderSize).
size_t payloadSize(MsgType t) noexcept;

// Serial-number difference a - b of two 32-bit sequence numbers or ids (RFC 1982): negative
// when a is older, correct across wrap-around. Real-time safe.
[[nodiscard]] constexpr int32_t seqDiff(uint32_t a, uint32_t b) noexcept {
  return static_cast<int32_t>(a - b);
}

// Per-reason counters of rejected datagrams; one writer thread, any reader.
class RejectCounters {
 public:
  void count(DecodeError e) noexcept {
    auto& c = counts_[static_cast<size_t>(e)];
    c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  [[nodiscard]] uint64_t get(DecodeError e) const noexcept {
    return counts_[static_cast<size_t>(e)].load(std::memory_order_relaxed);
  }
  [[nodiscard]] uint64_t total() const noexcept;

 private:
  std::array<std::atomic<uint64_t>, kDecodeErrorCount> counts_{};
};

}  // namespace tele::net
