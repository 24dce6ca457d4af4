// The table-driven codec behind wire.hpp. A message type is one struct that declares its type
// code (kType), its payload size (kSize: the fixed part) and one field list, `fields(io, m)`, in
// wire order. The same list encodes (io a Writer), decodes with the value checks its field kinds
// carry (io a Reader), and sizes (io a Counter). A struct may add `DecodeError check() const`
// for what its fields cannot check alone (one field's range, fields that depend on each other);
// decoding calls it after the fields. A set of messages is a `std::variant` of the structs, and
// `MessageSet<Variant>` holds the type-code table, encode and decode for it. Adding a message is
// one struct and one line in the variant.
//
// Field kinds (little-endian): u8 u16 u32 u64 i16 i64 as they are; f32, f64 and vec3 must be
// finite (kNonFinite); quat is w x y z and of unit norm (kBadQuaternion); position is a vec3
// within kMaxCommandRange_m of the base (kOutOfRange); pose is a position then a quat; flag is a
// u8 of 0 or 1 and enumeration a u8 within the enum's range (kOutOfRange otherwise); reserved(n)
// writes n zero bytes and rejects others (kBadFlags); rest is the rest of the datagram (the last
// field, of a message with kTrailing).
//
// A datagram with several faults gets one reason, the first of kBadFlags, kNonFinite,
// kBadQuaternion, kOutOfRange it has, whichever fields hold them.
//
//   struct PingTestMsg {
//     static constexpr MsgType kType{30};
//     static constexpr size_t kSize = 8;
//     uint32_t id = 0;
//     template <class Io, class Self> static void fields(Io& io, Self& m) {
//       io.u32(m.id);
//       io.reserved(4);
//     }
//   };
//   using Set = MessageSet<std::variant<CommandMsg, PingTestMsg>>;
//   size_t n = Set::encode(header, Set::Payload{PingTestMsg{7}}, buf);
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <type_traits>
#include <variant>

#include "tele/net/wire.hpp"

namespace tele::net::codec {

// Payload bytes of a message's fields (the rest included). Real-time safe.
class Counter {
 public:
  void u8(const uint8_t&) noexcept { n_ += 1; }
  void u16(const uint16_t&) noexcept { n_ += 2; }
  void u32(const uint32_t&) noexcept { n_ += 4; }
  void u64(const uint64_t&) noexcept { n_ += 8; }
  void i16(const int16_t&) noexcept { n_ += 2; }
  void i64(const int64_t&) noexcept { n_ += 8; }
  void f32(const float&) noexcept { n_ += 4; }
  void f64(const double&) noexcept { n_ += 8; }
  void vec3(const Vec3&) noexcept { n_ += 24; }
  void position(const Vec3&) noexcept { n_ += 24; }
  void quat(const Quat&) noexcept { n_ += 32; }
  void pose(const Pose&) noexcept { n_ += 56; }
  void flag(const bool&) noexcept { n_ += 1; }
  template <class E>
  void enumeration(const E&, E, E) noexcept {
    n_ += 1;
  }
  void reserved(size_t n) noexcept { n_ += n; }
  void rest(const std::span<const uint8_t>& b) noexcept { n_ += b.size(); }
  [[nodiscard]] size_t size() const noexcept { return n_; }

 private:
  size_t n_ = 0;
};

// Writes fields at `p`, which the caller has sized with a Counter. Real-time safe.
class Writer {
 public:
  explicit Writer(uint8_t* p) noexcept : p_(p) {}
  void u8(const uint8_t& v) noexcept { *p_++ = v; }
  void u16(const uint16_t& v) noexcept { le(v, 2); }
  void u32(const uint32_t& v) noexcept { le(v, 4); }
  void u64(const uint64_t& v) noexcept { le(v, 8); }
  void i16(const int16_t& v) noexcept { le(static_cast<uint16_t>(v), 2); }
  void i64(const int64_t& v) noexcept { le(static_cast<uint64_t>(v), 8); }
  void f32(const float& v) noexcept { le(std::bit_cast<uint32_t>(v), 4); }
  void f64(const double& v) noexcept { le(std::bit_cast<uint64_t>(v), 8); }
  void vec3(const Vec3& v) noexcept {
    for (int i = 0; i < 3; ++i) f64(v[i]);
  }
  void position(const Vec3& v) noexcept { vec3(v); }
  void quat(const Quat& q) noexcept {
    f64(q.w());
    f64(q.x());
    f64(q.y());
    f64(q.z());
  }
  void pose(const Pose& X) noexcept {
    position(X.p);
    quat(X.q);
  }
  void flag(const bool& v) noexcept { *p_++ = v ? 1 : 0; }
  template <class E>
  void enumeration(const E& e, E, E) noexcept {
    *p_++ = static_cast<uint8_t>(e);
  }
  void reserved(size_t n) noexcept {
    std::memset(p_, 0, n);
    p_ += n;
  }
  void rest(const std::span<const uint8_t>& b) noexcept {
    if (!b.empty()) std::memcpy(p_, b.data(), b.size());
    p_ += b.size();
  }

 private:
  void le(uint64_t v, int bytes) noexcept {
    for (int i = 0; i < bytes; ++i) *p_++ = static_cast<uint8_t>(v >> (8 * i));
  }
  uint8_t* p_;
};

// Reads fields from [p, end), which the decoder has checked holds the payload, and keeps the
// first reason (in the order above) of any field that fails its kind's check; a field that
// fails keeps its default. Real-time safe.
class Reader {
 public:
  Reader(const uint8_t* p, const uint8_t* end) noexcept : p_(p), end_(end) {}
  void u8(uint8_t& v) noexcept { v = *p_++; }
  void u16(uint16_t& v) noexcept { v = static_cast<uint16_t>(le(2)); }
  void u32(uint32_t& v) noexcept { v = static_cast<uint32_t>(le(4)); }
  void u64(uint64_t& v) noexcept { v = le(8); }
  void i16(int16_t& v) noexcept { v = static_cast<int16_t>(le(2)); }
  void i64(int64_t& v) noexcept { v = static_cast<int64_t>(le(8)); }
  void f32(float& v) noexcept {
    v = std::bit_cast<float>(static_cast<uint32_t>(le(4)));
    if (!std::isfinite(v)) fail(DecodeError::kNonFinite);
  }
  void f64(double& v) noexcept {
    v = std::bit_cast<double>(le(8));
    if (!std::isfinite(v)) fail(DecodeError::kNonFinite);
  }
  void vec3(Vec3& v) noexcept {
    for (int i = 0; i < 3; ++i) f64(v[i]);
  }
  void position(Vec3& v) noexcept {
    vec3(v);
    if (v.allFinite() && v.norm() > kMaxCommandRange_m) fail(DecodeError::kOutOfRange);
  }
  void quat(Quat& q) noexcept {
    double w = 0.0, x = 0.0, y = 0.0, z = 0.0;
    f64(w);
    f64(x);
    f64(y);
    f64(z);
    q = Quat(w, x, y, z);
    if (q.coeffs().allFinite() && std::abs(q.norm() - 1.0) > kUnitQuatTolerance) {
      fail(DecodeError::kBadQuaternion);
    }
  }
  void pose(Pose& X) noexcept {
    position(X.p);
    quat(X.q);
  }
  void flag(bool& v) noexcept {
    const uint8_t b = *p_++;
    if (b > 1) fail(DecodeError::kOutOfRange);
    v = b == 1;
  }
  template <class E>
  void enumeration(E& e, E first, E last) noexcept {
    const uint8_t b = *p_++;
    if (b < static_cast<uint8_t>(first) || b > static_cast<uint8_t>(last)) {
      fail(DecodeError::kOutOfRange);
    } else {
      e = static_cast<E>(b);
    }
  }
  void reserved(size_t n) noexcept {
    for (size_t i = 0; i < n; ++i) {
      if (*p_++ != 0) fail(DecodeError::kBadFlags);
    }
  }
  void rest(std::span<const uint8_t>& b) noexcept {
    b = std::span<const uint8_t>(p_, static_cast<size_t>(end_ - p_));
    p_ = end_;
  }

  // Keeps `e` when it comes before the reason kept so far (kOk comes last).
  void fail(DecodeError e) noexcept {
    if (rank(e) < rank(error_)) error_ = e;
  }
  [[nodiscard]] DecodeError error() const noexcept { return error_; }

 private:
  static int rank(DecodeError e) noexcept {
    switch (e) {
      case DecodeError::kBadFlags: return 0;
      case DecodeError::kNonFinite: return 1;
      case DecodeError::kBadQuaternion: return 2;
      case DecodeError::kOutOfRange: return 3;
      case DecodeError::kOk: return 5;
      default: return 4;
    }
  }
  uint64_t le(int bytes) noexcept {
    uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) v |= static_cast<uint64_t>(*p_++) << (8 * i);
    return v;
  }
  const uint8_t* p_;
  const uint8_t* end_;
  DecodeError error_ = DecodeError::kOk;
};

template <class M>
concept Checked = requires(const M& m) {
  { m.check() } -> std::same_as<DecodeError>;
};

template <class M>
constexpr bool trailing() noexcept {
  if constexpr (requires { M::kTrailing; }) {
    return M::kTrailing;
  } else {
    return false;
  }
}

template <class Variant>
class MessageSet;

template <class... Ms>
class MessageSet<std::variant<Ms...>> {
 public:
  using Payload = std::variant<Ms...>;
  static constexpr size_t kCount = sizeof...(Ms);
  static_assert(kCount < 255, "a message set holds fewer than 255 types");

  // The type code that carries `p`. Real-time safe.
  static constexpr MsgType typeOf(const Payload& p) noexcept { return kTypes[p.index()]; }
  // The fixed payload size of a type code, 0 when the set does not carry it.
  static constexpr size_t payloadSize(MsgType t) noexcept {
    const uint8_t i = kIndex[static_cast<uint8_t>(t)];
    return i < kCount ? kSizes[i] : 0;
  }
  static constexpr bool carries(uint8_t type_byte) noexcept { return kIndex[type_byte] < kCount; }

  // As net::encode(). Real-time safe.
  static size_t encode(const Header& h, const Payload& p, std::span<uint8_t> out) noexcept {
    return std::visit(
        [&](const auto& m) -> size_t {
          using M = std::decay_t<decltype(m)>;
          Counter c;
          M::fields(c, m);
          const size_t size = kHeaderSize + c.size();
          if (out.size() < size || size > kMaxDatagram) return 0;
          Writer w(out.data());
          w.u32(kMagic);
          w.u8(kProtocolVersion);
          w.enumeration(M::kType, M::kType, M::kType);
          w.u16(0);  // flags
          w.u32(h.seq);
          w.u16(static_cast<uint16_t>(c.size()));
          w.reserved(2);
          w.i64(h.sender_ns);
          M::fields(w, m);
          return size;
        },
        p);
  }

  // As net::decode(). Real-time safe.
  static DecodeError decode(std::span<const uint8_t> in, Header& header, Payload& out) noexcept {
    if (in.size() > kMaxDatagram) return DecodeError::kOversized;
    if (in.size() < kHeaderSize) return DecodeError::kTruncated;
    Reader r(in.data(), in.data() + in.size());
    uint32_t magic = 0;
    uint8_t version = 0;
    uint8_t type_byte = 0;
    uint16_t flags = 0;
    uint16_t payload_len = 0;
    uint16_t reserved = 0;
    r.u32(magic);
    if (magic != kMagic) return DecodeError::kBadMagic;
    r.u8(version);
    if (version != kProtocolVersion) return DecodeError::kBadVersion;
    r.u8(type_byte);
    if (!carries(type_byte)) return DecodeError::kUnknownType;
    const uint8_t i = kIndex[type_byte];
    r.u16(flags);
    header.type = static_cast<MsgType>(type_byte);
    r.u32(header.seq);
    r.u16(payload_len);
    r.u16(reserved);
    r.i64(header.sender_ns);
    if (flags != 0 || reserved != 0) return DecodeError::kBadFlags;
    if (payload_len != in.size() - kHeaderSize) return DecodeError::kLengthMismatch;
    if (kTrailings[i] ? payload_len < kSizes[i] : payload_len != kSizes[i]) {
      return DecodeError::kBadPayloadSize;
    }
    return kDecoders[i](r, out);
  }

 private:
  template <class M>
  static DecodeError decodeAs(Reader& r, Payload& out) noexcept {
    M m;
    M::fields(r, m);
    if constexpr (Checked<M>) r.fail(m.check());
    if (r.error() == DecodeError::kOk) out.template emplace<M>(m);
    return r.error();
  }

  static constexpr std::array<MsgType, kCount> kTypes{Ms::kType...};
  static constexpr std::array<size_t, kCount> kSizes{Ms::kSize...};
  static constexpr std::array<bool, kCount> kTrailings{trailing<Ms>()...};
  static constexpr std::array<DecodeError (*)(Reader&, Payload&) noexcept, kCount> kDecoders{
      &decodeAs<Ms>...};
  // Type code -> index in Ms (kCount: not carried).
  static constexpr std::array<uint8_t, 256> kIndex = [] {
    std::array<uint8_t, 256> a{};
    a.fill(static_cast<uint8_t>(kCount));
    uint8_t i = 0;
    ((a[static_cast<uint8_t>(Ms::kType)] = i++), ...);
    return a;
  }();
  static_assert(
      [] {
        size_t carried = 0;
        for (const uint8_t i : kIndex) carried += i < kCount ? 1 : 0;
        return carried == kCount;
      }(),
      "two messages of a set share a type code");
  static_assert(((static_cast<uint8_t>(Ms::kType) != 0) && ...), "type code 0 is not a type");
};

}  // namespace tele::net::codec
