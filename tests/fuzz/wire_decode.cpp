// Fuzz target: the wire decoder (net::decode, net/src/wire.cpp) on one datagram.
//
// The input is the datagram. Beyond the sanitizers' checks (no read outside it, no undefined
// behaviour), every rejection must carry a named reason, and every datagram the decoder accepts
// must encode back to exactly its own bytes: decode() is the inverse of encode() on all it takes,
// so no field is silently dropped, clamped or defaulted.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string_view>

#include "fuzz_support.hpp"
#include "tele/net/wire.hpp"

using namespace tele::net;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> in(data, size);
  Message m;
  const DecodeError e = decode(in, m);

  // Each rejection has a reason with a metrics name, and counts under it.
  TELE_FUZZ_CHECK(static_cast<size_t>(e) < kDecodeErrorCount);
  TELE_FUZZ_CHECK(std::string_view(decodeErrorName(e)) != "unknown");
  RejectCounters counters;
  if (e != DecodeError::kOk) {
    counters.count(e);
    TELE_FUZZ_CHECK(counters.total() == 1 && counters.get(e) == 1);
    return 0;
  }

  // Accepted: the header type names the payload, and the message encodes to the same bytes.
  TELE_FUZZ_CHECK(m.header.type == typeOf(m.payload));
  std::array<uint8_t, kMaxDatagram> out{};
  const size_t n = encode(m.header, m.payload, out);
  TELE_FUZZ_CHECK(n == size);
  TELE_FUZZ_CHECK(std::memcmp(out.data(), data, size) == 0);
  return 0;
}
