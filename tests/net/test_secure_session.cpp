#include "tele/net/secure_session.hpp"

#include <doctest/doctest.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>
#include <vector>

#include "rt_guard.hpp"
#include "tele/core/error.hpp"
#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;
using Kind = SecureSession::Opened::Kind;
using Bytes = std::vector<uint8_t>;

namespace {

constexpr int64_t kMs = 1'000'000;

std::string tempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("tele-secure-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir.string();
}

// An initiator and a responder with each other's identities pinned, and a clock.
struct Pair {
  IdentityKeys m = generateIdentity(), s = generateIdentity();
  SecureSession init{SecureRole::kInitiator, m, s.public_key, 100.0};
  SecureSession resp{SecureRole::kResponder, s, m.public_key, 100.0};
  int64_t now = 1000 * kMs;
  std::array<uint8_t, 2048> buf{};

  Bytes hello() {
    std::array<uint8_t, kHandshakeSize> h{};
    const size_t n = init.helloIfDue(now, h);
    return Bytes(h.begin(), h.begin() + static_cast<long>(n));
  }
  SecureSession::Opened toResp(const Bytes& d) { return resp.open(d, now, buf); }
  SecureSession::Opened toInit(const Bytes& d) { return init.open(d, now, buf); }
  // Hello, Reply, then one datagram from the initiator to confirm.
  void handshake() {
    const auto r = toResp(hello());
    REQUIRE(r.kind == Kind::kReply);
    REQUIRE(toInit(Bytes(r.bytes.begin(), r.bytes.end())).kind == Kind::kConsumed);
    REQUIRE(init.established());
    REQUIRE(toResp(seal(init, plain(0))).kind == Kind::kData);
    REQUIRE(resp.established());
  }
  static Bytes seal(SecureSession& from, const Bytes& p) {
    Bytes out(p.size() + kSealOverhead);
    const size_t n = from.seal(p, out);
    out.resize(n);
    return out;
  }
  // A real tele datagram, distinct per `i`.
  static Bytes plain(uint32_t i) {
    std::array<uint8_t, kMaxDatagram> b{};
    HeartbeatMsg hb{Role::kMaster, i, Pose{}};
    const size_t n = encode(Header{MsgType::kHeartbeat, i, int64_t{i}}, hb, b);
    return Bytes(b.begin(), b.begin() + static_cast<long>(n));
  }
};

}  // namespace

TEST_CASE("key files: written restricted, read back, refused when open to others or malformed") {
  const std::string dir = tempDir("keys");
  writeKeyDir(dir);
  struct stat st {};
  REQUIRE(::stat((dir + "/master.key").c_str(), &st) == 0);
  CHECK((st.st_mode & 0777) == 0600);
  REQUIRE(::stat(dir.c_str(), &st) == 0);
  CHECK((st.st_mode & 0777) == 0700);

  const IdentityKeys m = readSecretKeyFile(dir + "/master.key");
  CHECK(readPublicKeyFile(dir + "/master.pub") == m.public_key);
  CHECK(readPublicKeyFile(dir + "/slave.pub") != m.public_key);

  ::chmod((dir + "/master.key").c_str(), 0640);
  CHECK_THROWS_WITH_AS(readSecretKeyFile(dir + "/master.key"),
                       doctest::Contains("accessible by group or others (mode 0640)"), ConfigError);
  ::chmod((dir + "/master.key").c_str(), 0604);
  CHECK_THROWS_AS(readSecretKeyFile(dir + "/master.key"), ConfigError);
  CHECK_THROWS_WITH_AS(readSecretKeyFile(dir + "/missing.key"), doctest::Contains("No such file"),
                       ConfigError);
  // A public key is not a secret key, and the other way round.
  CHECK_THROWS_WITH_AS(readPublicKeyFile(dir + "/slave.key"), doctest::Contains("not a public"),
                       ConfigError);
  { std::ofstream(dir + "/bad.pub") << "tele-public-key-v1 zz" << std::string(62, '0') << "\n"; }
  CHECK_THROWS_WITH_AS(readPublicKeyFile(dir + "/bad.pub"), doctest::Contains("not hex"),
                       ConfigError);
  CHECK_THROWS_WITH_AS(readPublicKeyFile(dir), doctest::Contains("not a regular file"),
                       ConfigError);
  // Whoever can write the peer's public key could pin their own.
  ::chmod((dir + "/slave.pub").c_str(), 0664);
  CHECK_THROWS_WITH_AS(readPublicKeyFile(dir + "/slave.pub"),
                       doctest::Contains("writable by group or others (mode 0664): chmod 644"),
                       ConfigError);
  std::filesystem::remove_all(dir);
}

TEST_CASE("the handshake opens a session both ways; nothing is sealed before it") {
  Pair p;
  CHECK(Pair::seal(p.init, Pair::plain(1)).empty());
  CHECK(Pair::seal(p.resp, Pair::plain(1)).empty());
  p.handshake();
  for (uint32_t i = 1; i < 50; ++i) {
    const Bytes a = Pair::plain(i);
    const Bytes sealed = Pair::seal(p.init, a);
    CHECK(sealed.size() == a.size() + kSealOverhead);
    // Encrypted: the tele header does not appear in the clear.
    CHECK(std::search(sealed.begin(), sealed.end(), a.begin(), a.begin() + 8) == sealed.end());
    const auto o = p.toResp(sealed);
    REQUIRE(o.kind == Kind::kData);
    CHECK(Bytes(o.bytes.begin(), o.bytes.end()) == a);
    const auto back = p.toInit(Pair::seal(p.resp, a));
    REQUIRE(back.kind == Kind::kData);
    CHECK(Bytes(back.bytes.begin(), back.bytes.end()) == a);
  }
  CHECK(p.init.authRejected() == 0);
  CHECK(p.resp.authRejected() == 0);
  CHECK(p.resp.replayRejected() == 0);
  CHECK(p.init.metrics()["sessions"] == 1);
}

TEST_CASE("every single-bit change of a sealed datagram is rejected") {
  Pair p;
  p.handshake();
  const Bytes sealed = Pair::seal(p.init, Pair::plain(7));
  size_t rejected = 0;
  for (size_t byte = 0; byte < sealed.size(); ++byte) {
    for (int bit = 0; bit < 8; ++bit) {
      Bytes m = sealed;
      m[byte] ^= static_cast<uint8_t>(1u << bit);
      rejected += p.toResp(m).kind == Kind::kRejected;
    }
  }
  CHECK(rejected == sealed.size() * 8);
  CHECK(p.resp.authRejected() + p.resp.replayRejected() == sealed.size() * 8);
  // Truncated, or a plain tele datagram: rejected too. The original still opens afterwards.
  CHECK(p.toResp(Bytes(sealed.begin(), sealed.end() - 1)).kind == Kind::kRejected);
  CHECK(p.toResp(Pair::plain(7)).kind == Kind::kRejected);
  CHECK(p.toResp(Bytes{}).kind == Kind::kRejected);
  CHECK(p.toResp(sealed).kind == Kind::kData);
}

TEST_CASE("replays are rejected; reordering within the window is accepted") {
  Pair p;
  p.handshake();
  std::vector<Bytes> d;
  for (uint32_t i = 0; i < kReplayWindow + 100; ++i)
    d.push_back(Pair::seal(p.init, Pair::plain(i)));
  // The first 500 in reverse order: all fresh.
  for (size_t i = 500; i-- > 0;) REQUIRE(p.toResp(d[i]).kind == Kind::kData);
  // Each again: replays.
  for (size_t i = 0; i < 500; ++i) REQUIRE(p.toResp(d[i]).kind == Kind::kRejected);
  CHECK(p.resp.replayRejected() == 500);
  // The newest, then one further back than the window: out of window, never opened.
  REQUIRE(p.toResp(d.back()).kind == Kind::kData);
  CHECK(p.toResp(d[600]).kind == Kind::kData);  // within the window behind the newest
  CHECK(p.toResp(d[10]).kind == Kind::kRejected);
  CHECK(p.resp.replayRejected() == 501);
  CHECK(p.resp.authRejected() == 0);
}

TEST_CASE("a peer with another identity cannot open a session") {
  Pair p;
  const IdentityKeys intruder = generateIdentity();
  // The intruder plays the master towards our slave: its Hello's signature does not verify.
  SecureSession fake_master(SecureRole::kInitiator, intruder, p.s.public_key, 100.0);
  std::array<uint8_t, kHandshakeSize> h{};
  REQUIRE(fake_master.helloIfDue(p.now, h) == kHandshakeSize);
  CHECK(p.toResp(Bytes(h.begin(), h.end())).kind == Kind::kRejected);
  CHECK(p.resp.authRejected() == 1);
  // The intruder plays the slave towards our master: its Reply does not verify.
  SecureSession fake_slave(SecureRole::kResponder, intruder, p.m.public_key, 100.0);
  std::array<uint8_t, 2048> b{};
  const auto r = fake_slave.open(p.hello(), p.now, b);
  REQUIRE(r.kind == Kind::kReply);
  CHECK(p.toInit(Bytes(r.bytes.begin(), r.bytes.end())).kind == Kind::kRejected);
  CHECK_FALSE(p.init.established());
}

TEST_CASE("a handshake of one channel is no handshake on the other") {
  Pair p;  // the control channel's pair (channel 0)
  SecureSession video_master(SecureRole::kInitiator, p.m, p.s.public_key, 100.0, 1);
  SecureSession video_slave(SecureRole::kResponder, p.s, p.m.public_key, 100.0, 1);
  std::array<uint8_t, kHandshakeSize> h{};
  REQUIRE(video_master.helloIfDue(p.now, h) == kHandshakeSize);
  // The video channel's Hello, same identities, sent to the control channel: refused.
  CHECK(p.toResp(Bytes(h.begin(), h.end())).kind == Kind::kRejected);
  CHECK(p.resp.authRejected() == 1);
  // A Reply of the video channel to the control channel's Hello: refused too.
  std::array<uint8_t, 2048> b{};
  const auto r = video_slave.open(p.hello(), p.now, b);
  CHECK(r.kind == Kind::kRejected);  // the control Hello is no Hello on video either
  CHECK_FALSE(p.init.established());
}

TEST_CASE("a replayed Hello never displaces the session; a rekey keeps in-flight data") {
  Pair p;
  const Bytes old_hello = p.hello();
  const auto r = p.toResp(old_hello);
  REQUIRE(p.toInit(Bytes(r.bytes.begin(), r.bytes.end())).kind == Kind::kConsumed);
  REQUIRE(p.toResp(Pair::seal(p.init, Pair::plain(0))).kind == Kind::kData);

  // The initiator hears nothing for longer than the rekey silence: a fresh handshake.
  p.now += 150 * kMs;
  const Bytes in_flight = Pair::seal(p.resp, Pair::plain(1));  // sealed under session 1
  const Bytes hello2 = p.hello();
  REQUIRE(hello2.size() == kHandshakeSize);
  CHECK(hello2 != old_hello);
  const auto r2 = p.toResp(hello2);
  REQUIRE(r2.kind == Kind::kReply);
  REQUIRE(p.toInit(Bytes(r2.bytes.begin(), r2.bytes.end())).kind == Kind::kConsumed);
  CHECK(p.toInit(in_flight).kind == Kind::kData);  // the previous session still opens
  REQUIRE(p.toResp(Pair::seal(p.init, Pair::plain(2))).kind == Kind::kData);
  CHECK(p.init.metrics()["sessions"] == 2);

  // An attacker replays the first Hello (it is validly signed): older than the live session's,
  // it is dropped before its signature is even checked.
  p.now += 10 * kMs;
  CHECK(p.toResp(old_hello).kind == Kind::kConsumed);
  CHECK(p.resp.metrics()["hellos_stale"] == 1);
  CHECK(p.toResp(Pair::seal(p.init, Pair::plain(3))).kind == Kind::kData);
  CHECK(p.toInit(Pair::seal(p.resp, Pair::plain(4))).kind == Kind::kData);
  CHECK(p.resp.metrics()["sessions"] == 2);

  // With the session dead (the master gone), the replay is answered, but the attacker cannot
  // confirm it, and the master's next Hello, newer, replaces it.
  p.now += 2000 * kMs;
  CHECK(p.toResp(old_hello).kind == Kind::kReply);
  const Bytes hello3 = p.hello();
  const auto r3 = p.toResp(hello3);
  REQUIRE(r3.kind == Kind::kReply);
  CHECK(p.toResp(old_hello).kind == Kind::kConsumed);  // cannot displace the newer one
  REQUIRE(p.toInit(Bytes(r3.bytes.begin(), r3.bytes.end())).kind == Kind::kConsumed);
  CHECK(p.toResp(Pair::seal(p.init, Pair::plain(5))).kind == Kind::kData);
  CHECK(p.resp.metrics()["sessions"] == 3);
  CHECK(p.resp.authRejected() == 0);
}

TEST_CASE("a flood of forged Hellos costs a bounded number of signature checks") {
  Pair p;
  p.handshake();
  // Well-formed Hellos with a newer time but no valid signature, 10000 within 100 ms.
  Bytes forged = p.hello();  // not yet due: empty
  CHECK(forged.empty());
  p.now += 300 * kMs;
  forged = p.hello();
  REQUIRE(forged.size() == kHandshakeSize);
  forged[kHandshakeSize - 1] ^= 1;  // signature broken
  for (int i = 0; i < 10000; ++i) {
    forged[9] = static_cast<uint8_t>(i);  // a different ephemeral key each time
    forged[10] = static_cast<uint8_t>(i >> 8);
    p.now += 10'000;  // 10 us apart
    (void)p.toResp(forged);
  }
  const auto m = p.resp.metrics();
  // The burst of 20 and 200/s over 100 ms: at most ~40 checked, the rest dropped unverified.
  CHECK(p.resp.authRejected() <= 45);
  CHECK(p.resp.authRejected() >= 20);
  CHECK(m["hellos_rate_limited"].get<uint64_t>() + p.resp.authRejected() == 10000);
}

TEST_CASE("a lost Reply: the Hello is sent again and answered with the same Reply") {
  Pair p;
  const Bytes h1 = p.hello();
  const auto r1 = p.toResp(h1);
  const Bytes reply1(r1.bytes.begin(), r1.bytes.end());
  CHECK(p.hello().empty());  // within the retry period
  p.now += 101 * kMs;
  const Bytes h2 = p.hello();
  CHECK(h2 == h1);
  const auto r2 = p.toResp(h2);
  CHECK(Bytes(r2.bytes.begin(), r2.bytes.end()) == reply1);
  REQUIRE(p.toInit(reply1).kind == Kind::kConsumed);
  // A duplicated Reply or Hello arriving late is harmless and not counted as an attack.
  CHECK(p.toInit(reply1).kind == Kind::kConsumed);
  REQUIRE(p.toResp(Pair::seal(p.init, Pair::plain(0))).kind == Kind::kData);
  CHECK(p.toResp(h1).kind == Kind::kConsumed);
  CHECK(p.init.authRejected() == 0);
  CHECK(p.resp.authRejected() == 0);
}

TEST_CASE("sealing from several threads during rekeys never repeats a nonce under a key") {
  Pair p;
  p.handshake();
  constexpr int kPerThread = 20000;
  std::vector<Bytes> sealed[2];
  std::atomic<bool> go{false};
  std::atomic<int> done{0};
  auto sender = [&](int k) {
    while (!go.load()) {
    }
    for (int i = 0; i < kPerThread; ++i) {
      Bytes b = Pair::seal(p.init, Pair::plain(static_cast<uint32_t>(i)));
      if (!b.empty()) sealed[k].push_back(std::move(b));
    }
    ++done;
  };
  std::thread a(sender, 0), b(sender, 1);
  go = true;
  // This thread (the receive thread's role) rekeys for as long as both seal, at least 20 times.
  int rekeys = 0;
  while (done.load() < 2 || rekeys < 20) {
    p.now += 250 * kMs;
    const auto r = p.toResp(p.hello());
    REQUIRE(r.kind == Kind::kReply);
    REQUIRE(p.toInit(Bytes(r.bytes.begin(), r.bytes.end())).kind == Kind::kConsumed);
    ++rekeys;
  }
  a.join();
  b.join();
  MESSAGE(rekeys << " rekeys during the sealing");
  std::set<std::pair<uint64_t, uint64_t>> nonces;  // (session id, counter)
  size_t total = 0;
  for (const auto& v : sealed) {
    for (const Bytes& d : v) {
      uint64_t sid = 0, ctr = 0;
      std::memcpy(&sid, d.data() + 8, 8);
      std::memcpy(&ctr, d.data() + 16, 8);
      nonces.emplace(sid, ctr);
      ++total;
    }
  }
  CHECK(total == 2 * kPerThread);
  CHECK(nonces.size() == total);
}

TEST_CASE("seal and open of data allocate nothing and take no lock") {
  if (!test::rtGuardActive()) {
    MESSAGE("skipped: " << std::string(test::rtGuardStatus()));
    return;
  }
  Pair p;
  p.handshake();
  const Bytes a = Pair::plain(3);
  std::array<uint8_t, kMaxLinkDatagram> out{};
  test::rtGuardReset();
  {
    test::RtSection s;
    for (int i = 0; i < 1000; ++i) {
      const size_t n = p.init.seal(a, out);
      (void)p.resp.open({out.data(), n}, p.now, p.buf);
    }
  }
  CHECK(test::rtGuardCounts().total() == 0);
  CHECK(p.resp.metrics()["opened"] == 1001);
}

TEST_CASE("a 3 s round trip: one handshake, no rekey while the first datagrams cross") {
  // 1.5 s each way; the rekey silence (100 ms) is far below the round trip.
  constexpr int64_t kOneWay = 1500 * kMs;
  Pair p;
  const Bytes h = p.hello();
  // The same Hello is retried every rekey period while no Reply comes; the responder answers
  // each copy with the same Reply.
  std::vector<Bytes> copies;
  for (int64_t t = 0; t < 2 * kOneWay; t += 100 * kMs) {
    p.now += 100 * kMs;
    const Bytes again = p.hello();
    if (!again.empty()) copies.push_back(again);
  }
  REQUIRE_FALSE(copies.empty());
  for (const Bytes& c : copies) CHECK(c == h);
  const auto r = p.toResp(h);
  REQUIRE(r.kind == Kind::kReply);
  REQUIRE(p.toInit(Bytes(r.bytes.begin(), r.bytes.end())).kind == Kind::kConsumed);
  REQUIRE(p.init.established());
  // The initiator streams; its first datagram reaches the responder 1.5 s later, the responder's
  // answer 3 s later. No fresh Hello meanwhile.
  const Bytes first = Pair::seal(p.init, Pair::plain(1));
  for (int64_t t = 0; t < 2 * kOneWay; t += 10 * kMs) {
    p.now += 10 * kMs;
    CHECK(p.hello().empty());
  }
  REQUIRE(p.toResp(first).kind == Kind::kData);
  REQUIRE(p.toInit(Pair::seal(p.resp, Pair::plain(2))).kind == Kind::kData);
  // From then on the ordinary rekey silence applies again.
  p.now += 50 * kMs;
  CHECK(p.hello().empty());
  p.now += 60 * kMs;
  CHECK_FALSE(p.hello().empty());
}
