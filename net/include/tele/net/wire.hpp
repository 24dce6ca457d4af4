// The tele wire protocol, version 1: explicit little-endian binary messages in UDP datagrams.
//
// Every datagram is one message: a 24-byte header, then a payload whose size is fixed per type.
//
//   offset size  field
//        0    4  magic 'T','E','L','E'
//        4    1  protocol version (1)
//        5    1  message type (MsgType)
//        6    2  flags (0 in version 1; reserved for authentication and encryption)
//        8    4  sequence number, per sender and channel
//       12    2  payload length in bytes
//       14    2  reserved (0)
//       16    8  sender timestamp: ns on the sender's monotonic clock
//       24       payload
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
#include <span>
#include <variant>

#include "tele/core/types.hpp"

namespace tele::net {

inline constexpr uint32_t kMagic = 0x454C4554;  // "TELE" in little-endian byte order
inline constexpr uint8_t kProtocolVersion = 1;
inline constexpr size_t kHeaderSize = 24;
// Largest datagram we send or accept: an Ethernet MTU minus IPv4 and UDP headers.
inline constexpr size_t kMaxDatagram = 1472;
// Largest hand position accepted in a command (m from the base); beyond is an attack or a bug.
inline constexpr double kMaxCommandRange_m = 5.0;

enum class MsgType : uint8_t {
  kCommand = 1,    // master -> slave: hand target and buttons
  kFtSample = 2,   // slave -> master: one force-torque sample, stamped at sensing time
  kHeartbeat = 3,  // both ways: liveness and role
  kClockPing = 4,  // master -> slave: clock-sync request (t1)
  kClockPong = 5,  // slave -> master: clock-sync reply (t1, t2, t3)
  // Reserved for later protocol versions; rejected as kUnsupportedType by version 1.
  kVideoFragment = 16,
  kCameraControl = 17,
  kCameraState = 18,
  kMotionReport = 19,
};

enum class Role : uint8_t { kMaster = 1, kSlave = 2 };

struct Header {
  MsgType type = MsgType::kHeartbeat;
  uint32_t seq = 0;
  int64_t sender_ns = 0;
};

struct CommandMsg {
  Pose X_base_hand;      // hand target in the robot base frame
  uint32_t buttons = 0;  // tele::ButtonBits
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

using Payload = std::variant<CommandMsg, FtSampleMsg, HeartbeatMsg, ClockPingMsg, ClockPongMsg>;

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

// Decodes one datagram into `out`. Never reads outside `in`. Real-time safe.
[[nodiscard]] DecodeError decode(std::span<const uint8_t> in, Message& out) noexcept;

// The message type that carries `p`.
MsgType typeOf(const Payload& p) noexcept;

// Encodes one message into `out` (at least kHeaderSize + payload bytes); returns the size
// written, or 0 when `out` is too small. The type written is typeOf(p); h.type is not used.
// Real-time safe.
size_t encode(const Header& h, const Payload& p, std::span<uint8_t> out) noexcept;

// Payload size of each type, 0 for types version 1 does not carry.
size_t payloadSize(MsgType t) noexcept;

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
