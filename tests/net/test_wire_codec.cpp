#include "tele/net/wire_codec.hpp"

#include <doctest/doctest.h>

#include <array>
#include <cstdint>
#include <variant>
#include <vector>

using namespace tele;
using namespace tele::net;

namespace {

// A message added by a test: one struct ...
struct ProbeTestMsg {
  static constexpr MsgType kType{30};
  static constexpr size_t kSize = 32;
  uint32_t id = 0;
  bool urgent = false;
  Vec3 where = Vec3::Zero();  // a position: within kMaxCommandRange_m

  template <class Io, class Self>
  static void fields(Io& io, Self& m) {
    io.u32(m.id);
    io.flag(m.urgent);
    io.reserved(3);
    io.position(m.where);
  }
};
// ... and one line.
using ProbeSet = codec::MessageSet<std::variant<CommandMsg, ProbeTestMsg>>;

template <class Set>
std::vector<uint8_t> encodedWith(const typename Set::Payload& p) {
  std::vector<uint8_t> buf(kMaxDatagram);
  const size_t n = Set::encode(Header{Set::typeOf(p), 5, 99}, p, buf);
  REQUIRE(n > 0);
  buf.resize(n);
  return buf;
}

// Every alternative of a set: its field list is as long as the size it declares.
template <class... Ms>
void checkSizes(std::variant<Ms...>*) {
  const auto one = [](auto m) {
    using M = decltype(m);
    codec::Counter c;
    M::fields(c, m);
    CAPTURE(static_cast<int>(M::kType));
    CHECK(c.size() == M::kSize);
  };
  (one(Ms{}), ...);
}

}  // namespace

TEST_CASE("a message added with one struct and one line encodes, decodes and is checked") {
  ProbeTestMsg probe;
  probe.id = 0xA0B0C0D0;
  probe.urgent = true;
  probe.where = Vec3(0.5, -0.25, 1.0);
  std::vector<uint8_t> b = encodedWith<ProbeSet>(probe);
  REQUIRE(b.size() == kHeaderSize + ProbeTestMsg::kSize);
  CHECK(b[5] == 30);
  CHECK(ProbeSet::payloadSize(MsgType{30}) == ProbeTestMsg::kSize);
  CHECK(ProbeSet::payloadSize(MsgType::kFtSample) == 0);  // not in this set

  Header h;
  ProbeSet::Payload out;
  REQUIRE(ProbeSet::decode(b, h, out) == DecodeError::kOk);
  const auto* back = std::get_if<ProbeTestMsg>(&out);
  REQUIRE(back != nullptr);
  CHECK(back->id == probe.id);
  CHECK(back->urgent);
  CHECK(back->where == probe.where);
  CHECK(h.seq == 5);

  // The field kinds' checks come with it: reserved bytes, a flag, a position's range.
  std::vector<uint8_t> bad = b;
  bad[kHeaderSize + 6] = 1;
  CHECK(ProbeSet::decode(bad, h, out) == DecodeError::kBadFlags);
  bad = b;
  bad[kHeaderSize + 4] = 2;
  CHECK(ProbeSet::decode(bad, h, out) == DecodeError::kOutOfRange);
  probe.where = Vec3(9.0, 0.0, 0.0);
  CHECK(ProbeSet::decode(encodedWith<ProbeSet>(probe), h, out) == DecodeError::kOutOfRange);
  // Several faults: the first reason in the documented order, whichever field holds it.
  bad = encodedWith<ProbeSet>(probe);
  bad[kHeaderSize + 5] = 7;
  CHECK(ProbeSet::decode(bad, h, out) == DecodeError::kBadFlags);

  // The set knows only its own types; tele's own decoder does not know this one.
  std::vector<uint8_t> ft = encodedWith<ProbeSet>(CommandMsg{});
  ft[5] = static_cast<uint8_t>(MsgType::kFtSample);
  CHECK(ProbeSet::decode(ft, h, out) == DecodeError::kUnknownType);
  Message m;
  CHECK(decode(encodedWith<ProbeSet>(ProbeTestMsg{}), m) == DecodeError::kUnknownType);
}

TEST_CASE("every tele message's field list is as long as the payload size it declares") {
  checkSizes(static_cast<Payload*>(nullptr));
  checkSizes(static_cast<ProbeSet::Payload*>(nullptr));
}
