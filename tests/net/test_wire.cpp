#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <memory>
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

}  // namespace

TEST_CASE("every message type round-trips exactly") {
  const std::vector<Payload> payloads = {
      sampleCommand(),
      sampleFt(),
      HeartbeatMsg{Role::kSlave, 99, Pose{Vec3(0.1, 0.2, 0.3), Quat::Identity()}},
      ClockPingMsg{5, 1'000'000'000'123},
      ClockPongMsg{5, 1'000'000'000'123, 2'000'000'000'000, 2'000'000'000'050},
  };
  for (const auto& p : payloads) {
    const auto b = encoded(p, 0xFFFFFFFEu, -7);
    CHECK(b.size() == kHeaderSize + payloadSize(typeOf(p)));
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
    b[5] = static_cast<uint8_t>(MsgType::kVideoFragment);
    CHECK(decodeBytes(b) == DecodeError::kUnsupportedType);
  }
  SUBCASE("flags and reserved bits") {
    auto b = good;
    b[6] = 1;
    CHECK(decodeBytes(b) == DecodeError::kBadFlags);
    b = good;
    b[15] = 1;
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

TEST_CASE("random and mutated input never reads out of bounds and is always classified") {
  std::mt19937_64 rng(1234);
  const std::vector<std::vector<uint8_t>> seeds = {encoded(sampleCommand()), encoded(sampleFt()),
                                                   encoded(HeartbeatMsg{Role::kSlave, 1, Pose{}}),
                                                   encoded(ClockPongMsg{1, 2, 3, 4})};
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
