// Fuzz target: the decryption layer (net::SecureSession, net/secure_session.hpp): a master
// (initiator) and a slave (responder) session with fixed identities, driven by a script of
// handshakes, sealed datagrams, deliveries, replays, corruptions and foreign datagrams.
//
// libsodium's random numbers are made deterministic for the run (a ChaCha20 stream restarted
// for every input, keyed by a hash of the input), so the same input always produces the same
// keys and datagrams, and another input's keys differ: a datagram sealed while running one input
// (which the fuzzer may copy into the next as "foreign" bytes) is no valid datagram in another.
//
// Input layout (fields little-endian; a short input reads zeros, see fuzz_support.hpp): records
// to the end of the input, each an op byte then its operands; before each record the clock
// advances by op >> 3 ms (0..31 ms).
//   op % 8 == 0  the master's helloIfDue(): a Hello, when due, goes into the slave's queue
//   op % 8 == 1  side byte (bit 0: 0 master, 1 slave), length byte n, n bytes: that side seals
//                them; the datagram goes into the other side's queue
//   op % 8 == 2  side byte, u16 index: the receiving side opens queued datagram index % size
//                (again: a duplicate, a replay; out of order: reordering). A Reply the slave
//                answers with goes into the master's queue
//   op % 8 == 3  side, index, u16 position, xor byte: the same with one byte corrupted
//   op % 8 == 4  side, index, u16 length: the same cut to that length (or padded with zeros)
//   op % 8 == 5  side, u16 length n, n bytes: a foreign datagram opened as it is
//   op % 8 == 6  side byte: that side's queue is emptied (a lost burst)
//   op % 8 == 7  the clock only
// Seeds are made by make_seeds.cpp.
//
// TELE_FUZZ_TRACE=1 in the environment prints each datagram's outcome.
//
// Checks beyond the sanitizers: a datagram is opened as data only if it is, byte for byte, one
// the other side sealed, with exactly the bytes sealed, and at most once (no replay, no forgery,
// no corruption accepted); every rejection is counted once as auth_rejected or replay_rejected;
// only the slave answers, and only with a handshake-sized Reply.
#include <sodium.h>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>
#include <span>
#include <vector>

#include "fuzz_support.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/wire.hpp"

using namespace tele::net;
using Kind = SecureSession::Opened::Kind;
using Bytes = std::vector<uint8_t>;

namespace {

constexpr int64_t kMs = 1'000'000;
constexpr double kRekeySilence_ms = 100.0;
// TELE_FUZZ_TRACE=1 in the environment prints every outcome (for reading a regression input).
const bool kTrace = std::getenv("TELE_FUZZ_TRACE") != nullptr;

// Deterministic random numbers: datagram k of the stream is ChaCha20 under (the input's hash,
// k).
uint64_t g_random_calls = 0;
std::array<unsigned char, randombytes_SEEDBYTES> g_input_hash{};

void deterministicBuf(void* const buf, const size_t size) {
  std::array<unsigned char, randombytes_SEEDBYTES> seed = g_input_hash;
  for (size_t i = 0; i < sizeof g_random_calls; ++i) {
    seed[i] ^= static_cast<unsigned char>(g_random_calls >> (8 * i));
  }
  ++g_random_calls;
  randombytes_buf_deterministic(buf, size, seed.data());
}
uint32_t deterministicRandom() {
  uint32_t v = 0;
  deterministicBuf(&v, sizeof v);
  return v;
}
const char* deterministicName() {
  return "tele-fuzz-deterministic";
}
randombytes_implementation g_deterministic = {deterministicName, deterministicRandom, nullptr,
                                              nullptr,           deterministicBuf,    nullptr};

IdentityKeys identity(uint8_t tag) {
  std::array<unsigned char, crypto_sign_SEEDBYTES> seed{};
  seed.fill(tag);
  IdentityKeys k;
  crypto_sign_seed_keypair(k.public_key.data(), k.secret_key.data(), seed.data());
  return k;
}

// One side: its session, the datagrams in flight to it, and what its peer sealed for it.
struct Side {
  SecureSession* session = nullptr;
  std::vector<Bytes> queue;
  std::map<Bytes, Bytes> sealed_for_me;  // sealed datagram -> plaintext
  std::set<Bytes> opened;                // sealed datagrams already opened as data
};

// Opens one datagram at `to` and checks the outcome; a Reply goes to `other`'s queue.
void deliver(Side& to, Side& other, bool to_is_slave, const Bytes& d, int64_t now_ns) {
  Bytes buf(std::max(d.size(), kHandshakeSize));
  const uint64_t rejected_before = to.session->authRejected() + to.session->replayRejected();
  const SecureSession::Opened r = to.session->open(d, now_ns, buf);
  const uint64_t rejected = to.session->authRejected() + to.session->replayRejected();
  if (kTrace) {
    static const char* const kNames[] = {"rejected", "data", "reply", "consumed"};
    std::fprintf(stderr, "%s opens %zu bytes: %s (auth_rejected %llu, replay_rejected %llu)\n",
                 to_is_slave ? "slave" : "master", d.size(), kNames[static_cast<int>(r.kind)],
                 static_cast<unsigned long long>(to.session->authRejected()),
                 static_cast<unsigned long long>(to.session->replayRejected()));
  }
  TELE_FUZZ_CHECK(rejected == rejected_before + (r.kind == Kind::kRejected ? 1 : 0));
  switch (r.kind) {
    case Kind::kData: {
      // Only what the peer sealed, exactly, once.
      const auto it = to.sealed_for_me.find(d);
      TELE_FUZZ_CHECK(it != to.sealed_for_me.end());
      TELE_FUZZ_CHECK(r.bytes.size() == it->second.size());
      TELE_FUZZ_CHECK(r.bytes.empty() ||
                      std::memcmp(r.bytes.data(), it->second.data(), r.bytes.size()) == 0);
      TELE_FUZZ_CHECK(to.opened.insert(d).second);
      TELE_FUZZ_CHECK(to.session->established());
      break;
    }
    case Kind::kReply:
      TELE_FUZZ_CHECK(to_is_slave && r.bytes.size() == kHandshakeSize);
      other.queue.emplace_back(r.bytes.begin(), r.bytes.end());
      break;
    case Kind::kRejected:
    case Kind::kConsumed: TELE_FUZZ_CHECK(r.bytes.empty()); break;
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  randombytes_set_implementation(&g_deterministic);
  if (sodium_init() < 0) tele::fuzz::checkFailed("sodium_init", __FILE__, __LINE__);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  g_random_calls = 0;
  crypto_generichash(g_input_hash.data(), g_input_hash.size(), data, size, nullptr, 0);
  static const IdentityKeys kMasterId = identity(1), kSlaveId = identity(2);
  SecureSession master(SecureRole::kInitiator, kMasterId, kSlaveId.public_key, kRekeySilence_ms);
  SecureSession slave(SecureRole::kResponder, kSlaveId, kMasterId.public_key, kRekeySilence_ms);
  std::array<Side, 2> sides;
  sides[0].session = &master;
  sides[1].session = &slave;

  tele::fuzz::ByteReader in({data, size});
  int64_t now_ns = 1'000 * kMs;
  while (!in.empty()) {
    const uint8_t op = in.take<uint8_t>();
    now_ns += (op >> 3) * kMs;
    switch (op % 8) {
      case 0: {
        Bytes hello(kHandshakeSize);
        const size_t n = master.helloIfDue(now_ns, hello);
        TELE_FUZZ_CHECK(n == 0 || n == kHandshakeSize);
        if (n > 0) sides[1].queue.push_back(hello);
        break;
      }
      case 1: {
        const size_t from = in.take<uint8_t>() & 1;
        const auto plain = in.takeBytes(in.take<uint8_t>());
        Bytes out(plain.size() + kSealOverhead);
        const size_t n = sides[from].session->seal(plain, out);
        TELE_FUZZ_CHECK(n == 0 || n == out.size());
        TELE_FUZZ_CHECK((n > 0) == sides[from].session->established());
        if (n == 0) break;
        Side& to = sides[from ^ 1];
        // A counter never repeats, so no two sealed datagrams are the same.
        TELE_FUZZ_CHECK(to.sealed_for_me.emplace(out, Bytes(plain.begin(), plain.end())).second);
        to.queue.push_back(out);
        break;
      }
      case 2:
      case 3:
      case 4: {
        const size_t side = in.take<uint8_t>() & 1;
        const size_t index = in.take<uint16_t>();
        Side& to = sides[side];
        if (to.queue.empty()) break;
        Bytes d = to.queue[index % to.queue.size()];
        if (op % 8 == 3 && !d.empty()) {
          const size_t at = in.take<uint16_t>() % d.size();
          d[at] = static_cast<uint8_t>(d[at] ^ (in.take<uint8_t>() | 1));
        } else if (op % 8 == 4) {
          d.resize(in.take<uint16_t>() % (kMaxLinkDatagram + 64));
        }
        deliver(to, sides[side ^ 1], side == 1, d, now_ns);
        break;
      }
      case 5: {
        const size_t side = in.take<uint8_t>() & 1;
        const auto bytes = in.takeBytes(in.take<uint16_t>());
        deliver(sides[side], sides[side ^ 1], side == 1, Bytes(bytes.begin(), bytes.end()), now_ns);
        break;
      }
      case 6: sides[in.take<uint8_t>() & 1].queue.clear(); break;
      default: break;
    }
  }
  return 0;
}
