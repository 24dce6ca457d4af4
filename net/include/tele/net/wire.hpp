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
// must be of unit norm (within kUnitQuatTolerance, else kBadQuaternion); positions farther than
// kMaxCommandRange_m from the base are rejected (kOutOfRange). float fields must be finite
// (kNonFinite). Integers are unsigned unless marked int16 or int64 (two's complement);
// timestamps are int64 ns. A datagram with several faults gets the first of kBadFlags,
// kNonFinite, kBadQuaternion, kOutOfRange it has.
//
// Each message's payload is its struct's field list (`fields`, below, in wire order, with the
// offsets), read and written by the table-driven codec (wire_codec.hpp).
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
// How far from 1 a quaternion's norm may be.
inline constexpr double kUnitQuatTolerance = 1e-3;
// Size of the fixed part of a kVideoFragment payload; the fragment's bytes follow it.
inline constexpr size_t kVideoFragmentFixedSize = 32;
// Most frame bytes one kVideoFragment datagram can carry (1376).
inline constexpr size_t kMaxVideoFragmentData =
    kMaxDatagram - kHeaderSize - kVideoFragmentFixedSize;
// Largest encoded video frame the protocol describes (16 MiB); larger frame_bytes are rejected.
inline constexpr uint32_t kMaxFrameBytes = 16u << 20;
// Largest |zoom_steps| in one CameraControlMsg.
inline constexpr int16_t kMaxCameraZoomSteps = 100;
// Largest |pan_steps| and |tilt_steps| in one CameraControlMsg.
inline constexpr int16_t kMaxCameraPanTiltSteps = 1000;
// Largest cumulative port energy an EnergyMsg may carry (J): far beyond any session's.
inline constexpr double kMaxPortEnergy_J = 1e6;
// Bounds of a ModelUpdateMsg's surface: stiffness (N/m), damping (N*s/m), |point| (m).
inline constexpr double kMaxModelStiffness_N_per_m = 1e6;
inline constexpr double kMaxModelDamping_Ns_per_m = 1e4;
inline constexpr double kMaxModelOffset_m = 10.0;
// A ModelUpdateMsg this many estimates behind the newest held is a restarted slave's (its count
// began again), not a late one.
inline constexpr int32_t kModelRestartBehind = 1000;
// Highest frame rate a CameraStateMsg may report (frames/s).
inline constexpr float kMaxCameraFps = 1000.0f;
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
  kEnergy = 8,          // both ways: the sender's port energies (passivity control)
  kModelUpdate = 9,     // slave -> master: the estimated surface (control.architecture local_model)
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

// CommandMsg::flags bit: the sender waits for this command's outcome: the slave reports
// kUnchanged or kRefused too, not only motions.
inline constexpr uint32_t kCommandReportResult = 1u << 0;

// Master -> slave: the hand target.
struct CommandMsg {
  static constexpr MsgType kType = MsgType::kCommand;
  static constexpr size_t kSize = 64;
  Pose X_base_hand;      // hand target in the robot base frame
  uint32_t buttons = 0;  // tele::ButtonBits
  uint32_t flags = 0;    // kCommandReportResult; other bits are rejected (kBadFlags)

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.pose(m.X_base_hand);  //  0  56
    io.u32(m.buttons);       // 56   4
    io.u32(m.flags);         // 60   4
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

// Slave -> master: one force-torque sample.
struct FtSampleMsg {
  static constexpr MsgType kType = MsgType::kFtSample;
  static constexpr size_t kSize = 104;
  uint64_t sample_index = 0;              // contiguous from the slave's first sample
  int64_t sensed_ns = 0;                  // slave clock, the moment the sensor was read
  Wrench w_sensor;                        // sensor frame: force (N), torque (N m)
  Quat R_base_sensor = Quat::Identity();  // orientation of the sensor in the base frame
  bool contact = false;

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u64(m.sample_index);         //   0   8
    io.i64(m.sensed_ns);            //   8   8
    io.vec3(m.w_sensor.force_N);    //  16  24
    io.vec3(m.w_sensor.torque_Nm);  //  40  24
    io.quat(m.R_base_sensor);       //  64  32
    io.flag(m.contact);             //  96   1
    io.reserved(7);                 //  97   7
  }
};

// Both ways: liveness, role, and the hand.
struct HeartbeatMsg {
  static constexpr MsgType kType = MsgType::kHeartbeat;
  static constexpr size_t kSize = 64;
  Role role = Role::kMaster;
  uint32_t last_seq_received = 0;
  Pose X_base_hand;  // slave: the hand's current pose; master: its current hand target

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.enumeration(m.role, Role::kMaster, Role::kSlave);  //  0   1
    io.reserved(3);                                       //  1   3
    io.u32(m.last_seq_received);                          //  4   4
    io.pose(m.X_base_hand);                               //  8  56
  }
};

struct ClockPingMsg {
  static constexpr MsgType kType = MsgType::kClockPing;
  static constexpr size_t kSize = 16;
  uint32_t ping_id = 0;
  int64_t t1_ns = 0;  // master clock, when sent

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.ping_id);  //  0  4
    io.reserved(4);     //  4  4
    io.i64(m.t1_ns);    //  8  8
  }
};

struct ClockPongMsg {
  static constexpr MsgType kType = MsgType::kClockPong;
  static constexpr size_t kSize = 32;
  uint32_t ping_id = 0;
  int64_t t1_ns = 0;  // echoed from the ping
  int64_t t2_ns = 0;  // slave clock, ping received
  int64_t t3_ns = 0;  // slave clock, pong sent (>= t2)

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.ping_id);  //  0  4
    io.reserved(4);     //  4  4
    io.i64(m.t1_ns);    //  8  8
    io.i64(m.t2_ns);    // 16  8
    io.i64(m.t3_ns);    // 24  8
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

enum class VideoCodec : uint8_t { kJpeg = 1 };

// One fragment of an encoded video frame, slave -> master on its own socket (see
// video_fragmenter.hpp and frame_reassembly.hpp): a fixed part, then the fragment's bytes to the
// end of the datagram. `data` is not owned: encode() copies it into the datagram; decode() points
// it into the datagram it decoded (valid as long as those bytes are).
struct VideoFragmentMsg {
  static constexpr MsgType kType = MsgType::kVideoFragment;
  static constexpr size_t kSize = kVideoFragmentFixedSize;
  static constexpr bool kTrailing = true;
  uint32_t frame_id = 0;
  uint16_t fragment_index = 0;  // 0 .. fragment_count - 1
  uint16_t fragment_count = 1;  // >= 1
  int64_t capture_ns = 0;       // slave clock, when the frame was captured
  uint32_t frame_bytes = 0;     // size of the whole encoded frame (<= kMaxFrameBytes)
  uint32_t offset = 0;          // where `data` goes in the frame (offset + size <= frame_bytes)
  uint16_t width = 0;           // px, > 0
  uint16_t height = 0;          // px, > 0
  VideoCodec codec = VideoCodec::kJpeg;
  uint8_t quality = 0;  // encoder quality setting, carried as is
  std::span<const uint8_t> data;

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.frame_id);                                             //  0  4
    io.u16(m.fragment_index);                                       //  4  2
    io.u16(m.fragment_count);                                       //  6  2
    io.i64(m.capture_ns);                                           //  8  8
    io.u32(m.frame_bytes);                                          // 16  4
    io.u32(m.offset);                                               // 20  4
    io.u16(m.width);                                                // 24  2
    io.u16(m.height);                                               // 26  2
    io.enumeration(m.codec, VideoCodec::kJpeg, VideoCodec::kJpeg);  // 28  1
    io.u8(m.quality);                                               // 29  1
    io.reserved(2);                                                 // 30  2
    io.rest(m.data);                                                // 32
  }
  [[nodiscard]] DecodeError check() const noexcept;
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
  static constexpr MsgType kType = MsgType::kCameraControl;
  static constexpr size_t kSize = 40;
  CameraOp op = CameraOp::kZoomSteps;
  int16_t zoom_steps = 0;   // kZoomSteps: > 0 zooms in (|v| <= kMaxCameraZoomSteps)
  int16_t pan_steps = 0;    // kPanTiltSteps: > 0 pans left (|v| <= kMaxCameraPanTiltSteps)
  int16_t tilt_steps = 0;   // kPanTiltSteps: > 0 tilts up (|v| <= kMaxCameraPanTiltSteps)
  double pan_rad = 0.0;     // kSetPanTilt: absolute (rad, |v| <= pi)
  double tilt_rad = 0.0;    // kSetPanTilt: absolute (rad, |v| <= pi/2)
  double hfov_rad = 0.0;    // kSetZoom: horizontal field of view (rad, 0 < v < pi)
  bool on = false;          // kFollowHand: true turns follow-hand on
  uint32_t control_id = 0;  // any value; echoed as CameraStateMsg::last_control_id once applied

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.enumeration(m.op, CameraOp::kZoomSteps, CameraOp::kSetZoom);  //  0  1
    io.flag(m.on);                                                   //  1  1
    io.i16(m.zoom_steps);                                            //  2  2
    io.i16(m.pan_steps);                                             //  4  2
    io.i16(m.tilt_steps);                                            //  6  2
    io.u32(m.control_id);                                            //  8  4
    io.reserved(4);                                                  // 12  4
    io.f64(m.pan_rad);                                               // 16  8
    io.f64(m.tilt_rad);                                              // 24  8
    io.f64(m.hfov_rad);                                              // 32  8
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

// What the slave's camera is doing now, slave -> master.
struct CameraStateMsg {
  static constexpr MsgType kType = MsgType::kCameraState;
  static constexpr size_t kSize = 48;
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

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.f64(m.pan_rad);          //  0  8
    io.f64(m.tilt_rad);         //  8  8
    io.f64(m.hfov_rad);         // 16  8
    io.u32(m.last_control_id);  // 24  4
    io.u32(m.frames_sent);      // 28  4
    io.f32(m.fps);              // 32  4
    io.u16(m.width);            // 36  2
    io.u16(m.height);           // 38  2
    io.u8(m.quality);           // 40  1
    io.flag(m.follow_hand);     // 41  1
    io.reserved(6);             // 42  6
  }
  [[nodiscard]] DecodeError check() const noexcept;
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
  static constexpr MsgType kType = MsgType::kMotionReport;
  static constexpr size_t kSize = 204;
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

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.enumeration(m.event, MotionEvent::kStarted, MotionEvent::kRefused);  //   0   1
    io.reserved(3);                                                         //   1   3
    io.u32(m.motion_id);                                                    //   4   4
    io.u32(m.command_seq);                                                  //   8   4
    io.u32(m.replans);                                                      //  12   4
    io.reserved(4);                                                         //  16   4
    io.i64(m.command_sent_ns);                                              //  20   8
    io.i64(m.command_received_ns);                                          //  28   8
    io.i64(m.motion_start_ns);                                              //  36   8
    io.i64(m.segment_start_ns);                                             //  44   8
    io.i64(m.event_ns);                                                     //  52   8
    io.pose(m.X_start);                                                     //  60  56
    io.pose(m.X_final);                                                     // 116  56
    io.position(m.p_segment_start);                                         // 172  24
    io.f64(m.L_mm);                                                         // 196   8
  }
  [[nodiscard]] DecodeError check() const noexcept;  // 0 <= L_mm <= kMaxMotionDistance_mm
};

// The arm's state at one control tick, slave -> master, sent periodically: the master draws the
// real arm from it and measures the discrepancy between the VR arm and the real one.
struct ArmStateMsg {
  static constexpr MsgType kType = MsgType::kArmState;
  static constexpr size_t kSize = 120;
  int64_t sampled_ns = 0;               // slave clock: the control tick the state is from
  Pose X_base_hand;                     // hand pose
  JointVector q = JointVector::Zero();  // joint angles (rad, |v| <= kMaxJointAngle_rad)
  uint32_t motion_id = 0;               // the current motion, or the last one when at rest
  bool moving = false;

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.i64(m.sampled_ns);                                 //   0   8
    io.pose(m.X_base_hand);                               //   8  56
    for (int i = 0; i < kArmJoints; ++i) io.f64(m.q[i]);  //  64  48
    io.u32(m.motion_id);                                  // 112   4
    io.flag(m.moving);                                    // 116   1
    io.reserved(3);                                       // 117   3
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

// What a kEStop asks of the slave.
enum class EStopAction : uint8_t {
  kEngage = 1,  // hold the arm and refuse every command until cleared (latched)
  kClear = 2,   // release the latch: commands are obeyed again
};

// Engage or clear the slave's e-stop, master -> slave, on the control socket. Engaged, the
// slave holds the arm and refuses every command until a clear arrives; a clear older (header
// sender timestamp) than the newest engage of the same master is ignored, so that a delayed clear
// cannot release a newer stop. The master repeats its request with its heartbeats until the
// slave's SafetyStateMsg agrees.
struct EStopMsg {
  static constexpr MsgType kType = MsgType::kEStop;
  static constexpr size_t kSize = 8;
  EStopAction action = EStopAction::kEngage;
  uint32_t request_id = 0;  // any value; echoed as SafetyStateMsg::last_estop_id once applied

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.enumeration(m.action, EStopAction::kEngage, EStopAction::kClear);  // 0  1
    io.reserved(3);                                                       // 1  3
    io.u32(m.request_id);                                                 // 4  4
  }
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
  kDevice = 7,      // the arm or the force-torque sensor reported a fault
};

// The slave's safety state, slave -> master on the control socket, with every heartbeat and at
// once when the e-stop changes.
struct SafetyStateMsg {
  static constexpr MsgType kType = MsgType::kSafetyState;
  static constexpr size_t kSize = 16;
  bool estop_engaged = false;
  SafetyStop last_stop = SafetyStop::kNone;
  uint32_t last_estop_id = 0;  // request id of the newest EStopMsg applied (0: none)
  uint32_t stops = 0;          // times the arm was held for safety, every reason (wraps)
  uint32_t refused = 0;        // commands refused for safety (e-stop, workspace, contact; wraps)
  bool resume_guard = false;   // after a watchdog stop: only a target near the held hand, until
                               // one is obeyed (the master re-anchors to it)

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.flag(m.estop_engaged);                                             //  0  1
    io.enumeration(m.last_stop, SafetyStop::kNone, SafetyStop::kDevice);  //  1  1
    io.flag(m.resume_guard);                                              //  2  1
    io.reserved(1);                                                       //  3  1
    io.u32(m.last_estop_id);                                              //  4  4
    io.u32(m.stops);                                                      //  8  4
    io.u32(m.refused);                                                    // 12  4
  }
};

// Stable snake_case name of a safety stop reason, as used in metrics ("none", "watchdog",
// "estop", "workspace", "hand_speed", "joint_speed", "contact", "device"). Real-time safe.
const char* safetyStopName(SafetyStop s) noexcept;

// The energies at the sender's port of the communication channel since its epoch began, both
// ways on the control socket when control.architecture = "tdpa" (docs/passivity.md): the master
// sends one with every command, the slave one with every FT sample. Both only grow within an
// epoch, so the newest value is also the largest: a lost one is made good by the next, and one
// that arrives late (smaller than what is held) is ignored. The master starts an epoch each time
// its mapping anchors; the slave takes the newest epoch it hears and echoes it.
struct EnergyMsg {
  static constexpr MsgType kType = MsgType::kEnergy;
  static constexpr size_t kSize = 32;
  uint32_t epoch = 0;
  // From a local_model master: it renders the measured force (its model was refused), so the
  // slave's passivity controller holds its setpoint back as under tdpa.
  bool direct_feedback = false;
  double in_J = 0.0;    // energy into the channel at the sender's port (0..kMaxPortEnergy_J)
  double out_J = 0.0;   // energy out of the channel at the sender's port (0..kMaxPortEnergy_J)
  int64_t port_ns = 0;  // sender's clock: the tick the energies are from

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.epoch);             //  0  4
    io.flag(m.direct_feedback);  //  4  1
    io.reserved(3);              //  5  3
    io.f64(m.in_J);              //  8  8
    io.f64(m.out_J);             // 16  8
    io.i64(m.port_ns);           // 24  8
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

// The surface the tool touches as the slave estimates it (control.architecture = "local_model",
// docs/local-model.md), slave -> master on the control socket: the plane through `point` with the
// unit outward normal n (base frame; the plane the tool's centre meets, a tip radius off the
// surface) and the contact law f = stiffness * depth + damping * depth rate along n, depth =
// n.(point - x) for the tool's centre x. Sent at most every 10 ms while the
// estimate moves, every 100 ms otherwise; estimate_seq grows with each estimate, so that a late
// one (older than what the master holds) is dropped.
struct ModelUpdateMsg {
  static constexpr MsgType kType = MsgType::kModelUpdate;
  static constexpr size_t kSize = 104;
  uint32_t estimate_seq = 0;
  uint32_t episodes = 0;  // contact episodes the estimator has seen
  bool in_contact = false;
  bool touched = false;  // the estimate is from contact (else the master keeps its prior's law)
  Vec3 normal = Vec3::UnitZ();
  Vec3 point = Vec3::Zero();       // |v| <= kMaxModelOffset_m; near the contact
  double stiffness_N_per_m = 0.0;  // 0..kMaxModelStiffness_N_per_m
  double damping_Ns_per_m = 0.0;   // 0..kMaxModelDamping_Ns_per_m
  double confidence = 0.0;         // 0..1: 1 - the stiffness's relative standard error
  double force_N = 0.0;            // the contact force along n at sensing (>= 0)
  int64_t sensed_ns = 0;           // slave clock: the FT sample the estimate includes last

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.estimate_seq);       //  0  4
    io.u32(m.episodes);           //  4  4
    io.flag(m.in_contact);        //  8  1
    io.flag(m.touched);           //  9  1
    io.reserved(6);               // 10  6
    io.vec3(m.normal);            // 16 24
    io.vec3(m.point);             // 40 24
    io.f64(m.stiffness_N_per_m);  // 64  8
    io.f64(m.damping_Ns_per_m);   // 72  8
    io.f64(m.confidence);         // 80  8
    io.f64(m.force_N);            // 88  8
    io.i64(m.sensed_ns);          // 96  8
  }
  [[nodiscard]] DecodeError check() const noexcept;
};

// New alternatives are appended, so that the index of each existing one stays.
using Payload = std::variant<CommandMsg, FtSampleMsg, HeartbeatMsg, ClockPingMsg, ClockPongMsg,
                             VideoFragmentMsg, CameraControlMsg, CameraStateMsg, MotionReportMsg,
                             ArmStateMsg, EStopMsg, SafetyStateMsg, EnergyMsg, ModelUpdateMsg>;

struct Message {
  Header header;
  Payload payload;
};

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

// The order of a slave's model estimates: one newer than the last admitted is admitted, and so
// is one far behind it (kModelRestartBehind: a restarted slave, whose count began again); a late
// or replayed one is not. Real-time safe.
class EstimateOrder {
 public:
  [[nodiscard]] bool admit(uint32_t seq) noexcept {
    const int32_t ahead = have_ ? seqDiff(seq, last_) : 1;
    if (ahead <= 0 && ahead > -kModelRestartBehind) return false;
    have_ = true;
    last_ = seq;
    return true;
  }

 private:
  bool have_ = false;
  uint32_t last_ = 0;
};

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
