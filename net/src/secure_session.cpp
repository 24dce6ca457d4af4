#include "tele/net/secure_session.hpp"

#include <sodium.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/net/wire.hpp"

namespace tele::net {

static_assert(kSealOverhead == kMaxLinkDatagram - kMaxDatagram,
              "wire.hpp leaves room for exactly the security layer's overhead");

namespace {

constexpr std::array<uint8_t, 4> kSecureMagic = {'T', 'E', 'L', 'S'};
constexpr uint8_t kKindHello = 1, kKindReply = 2, kKindData = 3;
constexpr char kHelloContext[] = "tele-hello-v1";
constexpr char kReplyContext[] = "tele-reply-v1";
constexpr size_t kHelloSigned = 64, kReplySigned = 72;
// A Hello not answered within this long is replaced by a fresh one.
constexpr int64_t kHelloLifetimeNs = 5'000'000'000;
// The responder verifies at most this many new Hellos per second, in bursts of kHelloBurst (each
// costs a signature check): a flood of forged Hellos takes at most a few percent of its thread.
constexpr double kHellosPerS = 200.0, kHelloBurst = 20.0;
// A session that authenticated a datagram this recently is alive: only a newer Hello replaces it.
constexpr int64_t kAliveNs = 1'000'000'000;
constexpr const char* kSecretTag = "tele-secret-key-v1";
constexpr const char* kPublicTag = "tele-public-key-v1";

void startSodium() {
  if (sodium_init() < 0) throw Error("libsodium cannot start (sodium_init failed)");
}

void putU64(uint8_t* p, uint64_t v) noexcept {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
uint64_t getU64(const uint8_t* p) noexcept {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t{p[i]} << (8 * i);
  return v;
}

void writeOuterHeader(uint8_t* p, uint8_t kind) noexcept {
  std::memcpy(p, kSecureMagic.data(), 4);
  p[4] = kind;
  p[5] = p[6] = p[7] = 0;
}

// What a Hello or Reply signature covers: the context string, the channel, and the message's
// first `n` bytes (a Reply's include the Hello key it answers). The channel binds a handshake to
// its socket pair: a Hello of the video channel is no Hello on the control channel.
template <size_t N>
std::array<uint8_t, N + 1 + kReplySigned> signedBytes(const char (&context)[N], uint8_t channel,
                                                      const uint8_t* msg, size_t n) noexcept {
  std::array<uint8_t, N + 1 + kReplySigned> m{};
  std::memcpy(m.data(), context, N);
  m[N] = channel;
  std::memcpy(m.data() + N + 1, msg, n);
  return m;
}

template <size_t N>
void sign(const char (&context)[N], uint8_t channel, const uint8_t* msg, size_t n, uint8_t* sig,
          const IdentityKeys& self) noexcept {
  const auto m = signedBytes(context, channel, msg, n);
  crypto_sign_detached(sig, nullptr, m.data(), N + 1 + n, self.secret_key.data());
}

template <size_t N>
bool verify(const char (&context)[N], uint8_t channel, const uint8_t* msg, size_t n,
            const uint8_t* sig, const PublicKey& peer) noexcept {
  const auto m = signedBytes(context, channel, msg, n);
  return crypto_sign_verify_detached(sig, m.data(), N + 1 + n, peer.data()) == 0;
}

uint64_t sessionId(const uint8_t* init_eph, const uint8_t* resp_eph, uint8_t channel) noexcept {
  std::array<uint8_t, 65> both{};
  std::memcpy(both.data(), init_eph, 32);
  std::memcpy(both.data() + 32, resp_eph, 32);
  both[64] = channel;
  std::array<uint8_t, 8> h{};
  crypto_generichash(h.data(), h.size(), both.data(), both.size(), nullptr, 0);
  const uint64_t sid = getU64(h.data());
  return sid == 0 ? 1 : sid;  // 0 marks "no session"
}

std::string toHex(const uint8_t* p, size_t n) {
  std::string s(2 * n + 1, '\0');
  sodium_bin2hex(s.data(), s.size(), p, n);
  s.pop_back();
  return s;
}

// The hex key of a key file whose one line is "<tag> <hex>".
template <size_t N>
std::array<uint8_t, N> readKeyLine(const std::string& path, const char* tag, bool secret) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    throw ConfigError("key file " + path + ": " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) throw ConfigError("key file " + path + " is not a regular file");
  std::ostringstream mode;
  mode << std::oct << (st.st_mode & 0777);
  if (secret && (st.st_mode & 077) != 0) {
    throw ConfigError("secret key file " + path + " is accessible by group or others (mode 0" +
                      mode.str() + "): chmod 600 " + path);
  }
  // Whoever can write the peer's public key can pin their own.
  if (!secret && (st.st_mode & 022) != 0) {
    throw ConfigError("public key file " + path + " is writable by group or others (mode 0" +
                      mode.str() + "): chmod 644 " + path);
  }
  std::ifstream in(path);
  if (!in) throw ConfigError("key file " + path + ": " + std::strerror(errno));
  std::string word, hex, extra;
  if (!(in >> word >> hex) || (in >> extra) || word != tag || hex.size() != 2 * N) {
    throw ConfigError("key file " + path + " is not a " + (secret ? "secret" : "public") +
                      " key: expected one line '" + tag + " <" + std::to_string(2 * N) +
                      " hex digits>'");
  }
  std::array<uint8_t, N> key{};
  size_t len = 0;
  if (sodium_hex2bin(key.data(), N, hex.data(), hex.size(), nullptr, &len, nullptr) != 0 ||
      len != N) {
    throw ConfigError("key file " + path + " has a malformed key (not hex)");
  }
  return key;
}

}  // namespace

// ---- key files ---------------------------------------------------------------------------------

IdentityKeys generateIdentity() {
  startSodium();
  IdentityKeys k;
  crypto_sign_keypair(k.public_key.data(), k.secret_key.data());
  return k;
}

void writeIdentity(const std::string& dir, const std::string& name, const IdentityKeys& keys) {
  const std::string secret = dir + "/" + name + ".key", pub = dir + "/" + name + ".pub";
  auto write = [](const std::string& path, const std::string& line, mode_t mode) {
    std::filesystem::remove(path);
    {
      std::ofstream out(path);
      if (!out) throw Error("cannot write key file " + path);
    }
    // Restricted before the key goes in.
    if (::chmod(path.c_str(), mode) != 0) throw Error("cannot chmod key file " + path);
    std::ofstream out(path);
    out << line << "\n";
    if (!out) throw Error("cannot write key file " + path);
  };
  write(secret, std::string(kSecretTag) + " " + toHex(keys.secret_key.data(), 64), 0600);
  write(pub, std::string(kPublicTag) + " " + toHex(keys.public_key.data(), 32), 0644);
}

IdentityKeys readSecretKeyFile(const std::string& path) {
  startSodium();
  IdentityKeys k;
  k.secret_key = readKeyLine<64>(path, kSecretTag, true);
  crypto_sign_ed25519_sk_to_pk(k.public_key.data(), k.secret_key.data());
  return k;
}

PublicKey readPublicKeyFile(const std::string& path) {
  return readKeyLine<32>(path, kPublicTag, false);
}

void writeKeyDir(const std::string& dir) {
  std::error_code ec;
  // A directory made here is the owner's only; one that exists keeps its mode.
  if (std::filesystem::create_directories(dir, ec) && ::chmod(dir.c_str(), 0700) != 0) {
    throw Error("cannot chmod key directory " + dir);
  }
  if (ec) throw Error("cannot create key directory " + dir + ": " + ec.message());
  for (const char* side : {"master", "slave"}) writeIdentity(dir, side, generateIdentity());
}

// ---- session -----------------------------------------------------------------------------------

SecureSession::SecureSession(SecureRole role, const IdentityKeys& self, const PublicKey& peer,
                             double rekey_silence_ms, uint8_t channel)
    : role_(role),
      channel_(channel),
      self_(self),
      peer_(peer),
      rekey_ns_(msToNs(rekey_silence_ms)) {
  startSodium();
}

SecureSession::~SecureSession() {
  sodium_memzero(self_.secret_key.data(), self_.secret_key.size());
  sodium_memzero(pending_.eph_sk.data(), pending_.eph_sk.size());
  sodium_memzero(current_.key.data(), 32);
  sodium_memzero(previous_.key.data(), 32);
}

size_t SecureSession::seal(std::span<const uint8_t> plain, std::span<uint8_t> out) noexcept {
  if (out.size() < plain.size() + kSealOverhead) {
    unsealed_.fetch_add(1, std::memory_order_relaxed);
    return 0;
  }
  // Seqlock read of the active slot; a rekey during the read makes us read again.
  std::array<uint8_t, 32> key{};
  uint64_t sid = 0, counter = 0;
  for (;;) {
    TxSlot& slot = tx_[tx_active_.load(std::memory_order_acquire)];
    const uint64_t g1 = slot.gen.load(std::memory_order_acquire);
    if (g1 & 1) continue;
    sid = slot.sid.load(std::memory_order_relaxed);
    if (sid == 0) {
      unsealed_.fetch_add(1, std::memory_order_relaxed);
      return 0;
    }
    for (size_t i = 0; i < 4; ++i)
      putU64(key.data() + 8 * i, slot.key[i].load(std::memory_order_relaxed));
    counter = slot.counter.fetch_add(1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if (slot.gen.load(std::memory_order_relaxed) == g1) break;
  }
  uint8_t* p = out.data();
  writeOuterHeader(p, kKindData);
  putU64(p + 8, sid);
  putU64(p + 16, counter);
  std::array<uint8_t, crypto_aead_xchacha20poly1305_ietf_NPUBBYTES> nonce{};
  putU64(nonce.data(), counter);
  unsigned long long clen = 0;
  crypto_aead_xchacha20poly1305_ietf_encrypt(p + kSecureHeaderSize, &clen, plain.data(),
                                             plain.size(), p, kSecureHeaderSize, nullptr,
                                             nonce.data(), key.data());
  sodium_memzero(key.data(), key.size());
  sealed_.fetch_add(1, std::memory_order_relaxed);
  return kSecureHeaderSize + static_cast<size_t>(clen);
}

SecureSession::Opened SecureSession::reject(std::atomic<uint64_t>& counter) noexcept {
  counter.fetch_add(1, std::memory_order_relaxed);
  return {};
}

SecureSession::Opened SecureSession::open(std::span<const uint8_t> d, int64_t now_ns,
                                          std::span<uint8_t> buf) noexcept {
  if (d.size() < 8 || std::memcmp(d.data(), kSecureMagic.data(), 4) != 0 || d[5] || d[6] || d[7] ||
      buf.size() < std::max(d.size(), kHandshakeSize)) {
    return reject(auth_rejected_);
  }
  switch (d[4]) {
    case kKindData: return onData(d, now_ns, buf);
    case kKindHello:
      return role_ == SecureRole::kResponder ? onHello(d, now_ns, buf) : reject(auth_rejected_);
    case kKindReply:
      return role_ == SecureRole::kInitiator ? onReply(d, now_ns) : reject(auth_rejected_);
    default: return reject(auth_rejected_);
  }
}

SecureSession::Opened SecureSession::onData(std::span<const uint8_t> d, int64_t now_ns,
                                            std::span<uint8_t> buf) noexcept {
  if (d.size() < kSealOverhead) return reject(auth_rejected_);
  const uint64_t sid = getU64(d.data() + 8);
  const uint64_t counter = getU64(d.data() + 16);
  const bool is_pending = role_ == SecureRole::kResponder && pending_.active && pending_.rx.valid &&
                          pending_.rx.sid == sid;
  RxSession* rx = is_pending                                ? &pending_.rx
                  : current_.valid && current_.sid == sid   ? &current_
                  : previous_.valid && previous_.sid == sid ? &previous_
                                                            : nullptr;
  if (!rx) return reject(auth_rejected_);
  // Replay: checked before the (costlier) decryption, recorded only after it authenticates.
  uint64_t behind = 0;
  if (rx->any && counter <= rx->highest) {
    behind = rx->highest - counter;
    if (behind >= kReplayWindow || (rx->window[behind / 64] >> (behind % 64) & 1)) {
      return reject(replay_rejected_);
    }
  }
  std::array<uint8_t, crypto_aead_xchacha20poly1305_ietf_NPUBBYTES> nonce{};
  putU64(nonce.data(), counter);
  unsigned long long mlen = 0;
  if (crypto_aead_xchacha20poly1305_ietf_decrypt(
          buf.data(), &mlen, nullptr, d.data() + kSecureHeaderSize, d.size() - kSecureHeaderSize,
          d.data(), kSecureHeaderSize, nonce.data(), rx->key.data()) != 0) {
    return reject(auth_rejected_);
  }
  if (!rx->any || counter > rx->highest) {
    const uint64_t shift = rx->any ? counter - rx->highest : kReplayWindow;
    if (shift >= kReplayWindow) {
      rx->window.fill(0);
    } else {
      // Shift the bitmap by `shift` bits towards higher "behind" values.
      const size_t words = shift / 64, bits = shift % 64;
      for (size_t i = rx->window.size(); i-- > 0;) {
        uint64_t v = i >= words ? rx->window[i - words] << bits : 0;
        if (bits && i >= words + 1) v |= rx->window[i - words - 1] >> (64 - bits);
        rx->window[i] = v;
      }
    }
    rx->highest = counter;
    rx->any = true;
    rx->window[0] |= 1;
  } else {
    rx->window[behind / 64] |= uint64_t{1} << (behind % 64);
  }
  // The peer's first datagram under the session we confirmed: the handshake's grace is over.
  if (rx == &current_) confirm_grace_ns_ = 0;
  if (is_pending) {
    // The initiator has the keys of our Reply: the new session is confirmed.
    const RxSession confirmed = pending_.rx;
    confirmed_eph_ = pending_.init_eph_pk;
    confirmed_wall_ = pending_.hello_wall;
    pending_.active = false;
    promote(confirmed, pending_.tx_key, now_ns);
  }
  last_authentic_ns_ = now_ns;
  opened_.fetch_add(1, std::memory_order_relaxed);
  return {Opened::Kind::kData, buf.first(static_cast<size_t>(mlen))};
}

SecureSession::Opened SecureSession::onHello(std::span<const uint8_t> d, int64_t now_ns,
                                             std::span<uint8_t> buf) noexcept {
  if (d.size() != kHandshakeSize) return reject(auth_rejected_);
  // A late copy of the Hello whose session is already confirmed: nothing to do.
  if (current_.valid && std::memcmp(d.data() + 8, confirmed_eph_.data(), 32) == 0) {
    handshake_duplicates_.fetch_add(1, std::memory_order_relaxed);
    return {Opened::Kind::kConsumed, {}};
  }
  // A retransmission of the Hello we answered: the same Reply again, no new keys.
  if (pending_.active && std::memcmp(d.data() + 8, pending_.init_eph_pk.data(), 32) == 0) {
    std::memcpy(buf.data(), pending_.msg.data(), kHandshakeSize);
    replies_sent_.fetch_add(1, std::memory_order_relaxed);
    return {Opened::Kind::kReply, buf.first(kHandshakeSize)};
  }
  // Older than the live session's Hello, or than the one being answered: a replay, dropped
  // before the costly check (a forged newer time fails the signature).
  const auto sent_wall = static_cast<int64_t>(getU64(d.data() + 56));
  const bool alive = current_.valid && now_ns - last_authentic_ns_ < kAliveNs;
  const bool answering = pending_.active && now_ns - pending_.created_ns < kAliveNs;
  if ((alive && sent_wall <= confirmed_wall_) || (answering && sent_wall < pending_.hello_wall)) {
    hellos_stale_.fetch_add(1, std::memory_order_relaxed);
    return {Opened::Kind::kConsumed, {}};
  }
  if (!takeVerifyToken(now_ns)) return {Opened::Kind::kConsumed, {}};
  if (!verify(kHelloContext, channel_, d.data(), kHelloSigned, d.data() + kHelloSigned, peer_)) {
    return reject(auth_rejected_);
  }
  // Our half of the new session; it starts only when sealed data under it arrives.
  std::array<uint8_t, 32> eph_pk{}, eph_sk{}, rx_key{}, tx_key{};
  crypto_kx_keypair(eph_pk.data(), eph_sk.data());
  const bool ok = crypto_kx_server_session_keys(rx_key.data(), tx_key.data(), eph_pk.data(),
                                                eph_sk.data(), d.data() + 8) == 0;
  sodium_memzero(eph_sk.data(), eph_sk.size());
  if (!ok) return reject(auth_rejected_);
  pending_ = Pending{};
  pending_.active = true;
  std::memcpy(pending_.init_eph_pk.data(), d.data() + 8, 32);
  pending_.created_ns = pending_.sent_ns = now_ns;
  pending_.hello_wall = sent_wall;
  pending_.rx.valid = true;
  pending_.rx.sid = sessionId(d.data() + 8, eph_pk.data(), channel_);
  pending_.rx.key = rx_key;
  pending_.tx_key = tx_key;
  uint8_t* m = pending_.msg.data();
  writeOuterHeader(m, kKindReply);
  std::memcpy(m + 8, eph_pk.data(), 32);
  std::memcpy(m + 40, d.data() + 8, 32);
  sign(kReplyContext, channel_, m, kReplySigned, m + kReplySigned, self_);
  sodium_memzero(rx_key.data(), rx_key.size());
  sodium_memzero(tx_key.data(), tx_key.size());
  std::memcpy(buf.data(), m, kHandshakeSize);
  replies_sent_.fetch_add(1, std::memory_order_relaxed);
  return {Opened::Kind::kReply, buf.first(kHandshakeSize)};
}

bool SecureSession::takeVerifyToken(int64_t now_ns) noexcept {
  verify_tokens_ = std::min(
      kHelloBurst, verify_tokens_ + static_cast<double>(now_ns - tokens_ns_) * 1e-9 * kHellosPerS);
  tokens_ns_ = now_ns;
  if (verify_tokens_ < 1.0) {
    hellos_rate_limited_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  verify_tokens_ -= 1.0;
  return true;
}

SecureSession::Opened SecureSession::onReply(std::span<const uint8_t> d, int64_t now_ns) noexcept {
  if (d.size() == kHandshakeSize &&
      std::memcmp(d.data(), last_reply_.data(), kHandshakeSize) == 0) {
    // A copy of the Reply that started the current session.
    handshake_duplicates_.fetch_add(1, std::memory_order_relaxed);
    return {Opened::Kind::kConsumed, {}};
  }
  if (d.size() != kHandshakeSize || !pending_.active ||
      std::memcmp(d.data() + 40, pending_.eph_pk.data(), 32) != 0) {
    return reject(auth_rejected_);
  }
  // The Hello's key is public, so forged Replies are cheap to make: they draw on the same
  // budget of signature checks.
  if (!takeVerifyToken(now_ns)) return {Opened::Kind::kConsumed, {}};
  if (!verify(kReplyContext, channel_, d.data(), kReplySigned, d.data() + kReplySigned, peer_)) {
    return reject(auth_rejected_);
  }
  RxSession rx;
  std::array<uint8_t, 32> tx_key{};
  if (crypto_kx_client_session_keys(rx.key.data(), tx_key.data(), pending_.eph_pk.data(),
                                    pending_.eph_sk.data(), d.data() + 8) != 0) {
    return reject(auth_rejected_);
  }
  rx.valid = true;
  rx.sid = sessionId(pending_.eph_pk.data(), d.data() + 8, channel_);
  sodium_memzero(pending_.eph_sk.data(), pending_.eph_sk.size());
  // The peer switches to the new session once our first datagram under it arrives, so its own
  // first one comes a round trip after now: allow the handshake's time (first Hello to this
  // Reply, at least a round trip) on top of the rekey silence before calling the link quiet.
  confirm_grace_ns_ = now_ns - pending_.created_ns;
  pending_.active = false;
  std::memcpy(last_reply_.data(), d.data(), kHandshakeSize);
  promote(rx, tx_key, now_ns);
  sodium_memzero(tx_key.data(), tx_key.size());
  sodium_memzero(rx.key.data(), rx.key.size());
  return {Opened::Kind::kConsumed, {}};
}

void SecureSession::promote(const RxSession& rx, const std::array<uint8_t, 32>& tx_key,
                            int64_t now_ns) noexcept {
  if (current_.valid) previous_ = current_;
  current_ = rx;
  installTx(rx.sid, tx_key);
  last_authentic_ns_ = now_ns;
  sessions_.fetch_add(1, std::memory_order_relaxed);
  established_.store(true, std::memory_order_release);
}

void SecureSession::installTx(uint64_t sid, const std::array<uint8_t, 32>& key) noexcept {
  const uint32_t next = tx_active_.load(std::memory_order_relaxed) ^ 1u;
  TxSlot& slot = tx_[next];
  const uint64_t g = slot.gen.load(std::memory_order_relaxed);
  slot.gen.store(g + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  for (size_t i = 0; i < 4; ++i)
    slot.key[i].store(getU64(key.data() + 8 * i), std::memory_order_relaxed);
  slot.sid.store(sid, std::memory_order_relaxed);
  slot.counter.store(0, std::memory_order_relaxed);
  slot.gen.store(g + 2, std::memory_order_release);
  tx_active_.store(next, std::memory_order_release);
}

size_t SecureSession::helloIfDue(int64_t now_ns, std::span<uint8_t> out) noexcept {
  if (role_ != SecureRole::kInitiator || out.size() < kHandshakeSize) return 0;
  if (pending_.active && now_ns - pending_.created_ns < kHelloLifetimeNs) {
    // Waiting for the Reply: the same Hello again once per retry period.
    if (now_ns - pending_.sent_ns < rekey_ns_) return 0;
  } else {
    const bool quiet =
        !established() || now_ns - last_authentic_ns_ > rekey_ns_ + confirm_grace_ns_;
    if (!pending_.active && !quiet) return 0;
    // A new handshake: a fresh ephemeral key, signed by our identity.
    pending_ = Pending{};
    pending_.active = true;
    pending_.created_ns = now_ns;
    crypto_kx_keypair(pending_.eph_pk.data(), pending_.eph_sk.data());
    uint8_t* m = pending_.msg.data();
    writeOuterHeader(m, kKindHello);
    std::memcpy(m + 8, pending_.eph_pk.data(), 32);
    randombytes_buf(m + 40, 16);
    // Wall-clock time, so that Hellos are ordered across restarts of the master.
    putU64(m + 56, static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                             std::chrono::system_clock::now().time_since_epoch())
                                             .count()));
    sign(kHelloContext, channel_, m, kHelloSigned, m + kHelloSigned, self_);
  }
  pending_.sent_ns = now_ns;
  std::memcpy(out.data(), pending_.msg.data(), kHandshakeSize);
  hellos_sent_.fetch_add(1, std::memory_order_relaxed);
  return kHandshakeSize;
}

nlohmann::json SecureSession::metrics() const {
  return {{"mode", "secure"},
          {"role", role_ == SecureRole::kInitiator ? "initiator" : "responder"},
          {"established", established()},
          {"sessions", sessions_.load()},
          {"auth_rejected", auth_rejected_.load()},
          {"replay_rejected", replay_rejected_.load()},
          {"sealed", sealed_.load()},
          {"opened", opened_.load()},
          {"unsealed_no_session", unsealed_.load()},
          {"hellos_sent", hellos_sent_.load()},
          {"replies_sent", replies_sent_.load()},
          {"hellos_rate_limited", hellos_rate_limited_.load()},
          {"hellos_stale", hellos_stale_.load()},
          {"handshake_duplicates", handshake_duplicates_.load()}};
}

}  // namespace tele::net
