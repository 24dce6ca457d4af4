// Authenticated encryption of the link: a per-session key exchange between pinned long-term
// identities, then XChaCha20-Poly1305 on every datagram with a replay window (libsodium).
//
// Each side has a long-term Ed25519 identity (its secret key file) and pins the peer's public
// key. The master (initiator) opens a session with a signed Hello carrying a fresh X25519 key;
// the slave (responder) answers with a signed Reply carrying its own. Both derive a key per
// direction (crypto_kx). The initiator switches at once; the responder switches when the first
// datagram sealed under the new keys arrives, so a replayed Hello never displaces a session.
// A fresh handshake runs whenever the initiator has heard nothing authentic for the rekey
// silence (the peer restarted, or the link was down), so every reconnect is rekeyed. Right after
// a Reply that silence is lengthened by the handshake's own duration, since the responder's first
// datagram under the new session comes a round trip later: handshakes complete on any link whose
// round trip is below the Hello's lifetime (5 s).
//
// Secure datagrams (all integers little-endian):
//
//   offset size  field
//        0    4  magic 'T','E','L','S'
//        4    1  kind: 1 Hello (initiator -> responder), 2 Reply, 3 Data
//        5    3  reserved (0)
//
//   Hello (136 bytes): 8 initiator's ephemeral X25519 public key (32), 40 random (16),
//     56 wall-clock time of the Hello, int64 ns (8), 64 Ed25519 signature (64) of
//     "tele-hello-v1", the channel byte and bytes 0..63. While a session is alive the responder
//     ignores Hellos not newer than its own (replays), before checking their signature.
//   Reply (136 bytes): 8 responder's ephemeral public key (32), 40 the initiator's ephemeral
//     public key it answers (32), 72 Ed25519 signature (64) of "tele-reply-v1", the channel
//     byte and bytes 0..71.
//   Data: 8 session id (8: BLAKE2b of both ephemeral keys and the channel), 16 counter (8),
//     24 ciphertext of the tele datagram (wire.hpp) followed by the 16-byte Poly1305 tag. Bytes
//     0..23 are the additional data; the nonce is the counter, zero-padded to 24 bytes (a key
//     per session and direction, and the counter never repeats under a key).
//
// Receiving rejects, and counts: anything that does not authenticate (auth_rejected: forged,
// modified, plaintext, unknown session, bad signature) and anything already seen or older than
// the 1024-datagram window (replay_rejected). Nothing rejected reaches the caller.
//
//   SecureSession s(SecureRole::kInitiator, my_identity, peer_public_key, 100.0);
//   size_t n = s.seal(plain, out);        // any thread, real-time safe; 0: no session yet
//   auto r = s.open(datagram, now, buf);  // the receive thread only
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>

namespace tele::net {

inline constexpr size_t kSecureHeaderSize = 24;  // data: magic, kind, reserved, session, counter
inline constexpr size_t kSecureTagSize = 16;
// Bytes a sealed data datagram adds to the tele datagram inside it.
inline constexpr size_t kSealOverhead = kSecureHeaderSize + kSecureTagSize;
inline constexpr size_t kHandshakeSize = 136;
// Datagrams a receiver accepts out of order behind the newest (the replay window).
inline constexpr uint64_t kReplayWindow = 1024;

// A long-term Ed25519 identity (the secret key holds the public key in its second half).
struct IdentityKeys {
  std::array<uint8_t, 32> public_key{};
  std::array<uint8_t, 64> secret_key{};
};
using PublicKey = std::array<uint8_t, 32>;

// A new random identity. Throws tele::Error when libsodium cannot start.
IdentityKeys generateIdentity();
// Key files are one line of text: "tele-secret-key-v1 <128 hex>" or "tele-public-key-v1 <64
// hex>". Writing creates `dir/name.key` (mode 0600) and `dir/name.pub` (0644); throws
// tele::Error on failure.
void writeIdentity(const std::string& dir, const std::string& name, const IdentityKeys& keys);
// Throw tele::ConfigError naming the file: missing, not a regular file, readable or writable by
// group or others (secret keys only), or malformed.
IdentityKeys readSecretKeyFile(const std::string& path);
PublicKey readPublicKeyFile(const std::string& path);
// The key directory layout a profile's security.key_dir names: master.key, master.pub,
// slave.key, slave.pub. Creates `dir` (0700) when needed; throws tele::Error on failure.
void writeKeyDir(const std::string& dir);

enum class SecureRole : uint8_t { kInitiator, kResponder };

class SecureSession {
 public:
  // `rekey_silence_ms`: the initiator starts a fresh handshake after hearing nothing authentic
  // for this long (also the Hello retry period while no Reply comes). Throws tele::Error when
  // libsodium cannot start.
  // `channel` binds the handshakes to one socket pair (0 control, 1 video): a session of one
  // channel cannot be opened or confirmed with the other's messages.
  SecureSession(SecureRole role, const IdentityKeys& self, const PublicKey& peer,
                double rekey_silence_ms, uint8_t channel = 0);
  ~SecureSession();
  SecureSession(const SecureSession&) = delete;
  SecureSession& operator=(const SecureSession&) = delete;

  // Seals one tele datagram into `out` (at least plain.size() + kSealOverhead bytes). Returns
  // the sealed size, or 0 when no session is established yet or `out` is too small (counted).
  // Real-time safe; safe from any number of threads.
  size_t seal(std::span<const uint8_t> plain, std::span<uint8_t> out) noexcept;

  struct Opened {
    enum class Kind : uint8_t { kRejected, kData, kReply, kConsumed };
    Kind kind = Kind::kRejected;
    // kData: the tele datagram inside. kReply: a handshake reply to send back to the sender.
    std::span<const uint8_t> bytes;
  };
  // Opens one received datagram into `buf` (at least datagram.size() bytes and kHandshakeSize).
  // The receive thread only.
  Opened open(std::span<const uint8_t> datagram, int64_t now_ns, std::span<uint8_t> buf) noexcept;

  // Initiator: a Hello written into `out` (kHandshakeSize bytes) when one is due: no session
  // yet, the retry period passed without a Reply, or nothing authentic heard for the rekey
  // silence. Returns its size or 0. The receive thread only.
  size_t helloIfDue(int64_t now_ns, std::span<uint8_t> out) noexcept;

  // A session is established (the initiator got a Reply; the responder got sealed data).
  [[nodiscard]] bool established() const noexcept {
    return established_.load(std::memory_order_acquire);
  }
  [[nodiscard]] uint64_t authRejected() const noexcept { return auth_rejected_.load(); }
  [[nodiscard]] uint64_t replayRejected() const noexcept { return replay_rejected_.load(); }
  // Counters and state for the metrics files. Any thread.
  [[nodiscard]] nlohmann::json metrics() const;

 private:
  // Receiving keys of one session and its replay window. The receive thread only.
  struct RxSession {
    bool valid = false;
    uint64_t sid = 0;
    std::array<uint8_t, 32> key{};
    bool any = false;  // a datagram was accepted: `highest` and `window` mean something
    uint64_t highest = 0;
    std::array<uint64_t, kReplayWindow / 64> window{};  // bit i: counter highest - i seen
  };
  // Sending keys, written by the receive thread and read by any thread (a seqlock on `gen`:
  // odd while being written). Every field is atomic.
  struct TxSlot {
    std::atomic<uint64_t> gen{0};
    std::array<std::atomic<uint64_t>, 4> key{};
    std::atomic<uint64_t> sid{0};
    std::atomic<uint64_t> counter{0};
  };
  // The handshake in flight. Initiator: our ephemeral key and the Hello sent. Responder: the
  // Reply sent and the session it would start.
  struct Pending {
    bool active = false;
    std::array<uint8_t, 32> eph_pk{}, eph_sk{};  // initiator: ours
    std::array<uint8_t, 32> init_eph_pk{};       // responder: the Hello's
    std::array<uint8_t, kHandshakeSize> msg{};   // the Hello or Reply we sent
    int64_t created_ns = 0, sent_ns = 0;
    int64_t hello_wall = 0;            // responder: the Hello's wall-clock time
    RxSession rx;                      // responder: the unconfirmed session
    std::array<uint8_t, 32> tx_key{};  // responder: its sending key
  };

  Opened onHello(std::span<const uint8_t> d, int64_t now_ns, std::span<uint8_t> buf) noexcept;
  Opened onReply(std::span<const uint8_t> d, int64_t now_ns) noexcept;
  Opened onData(std::span<const uint8_t> d, int64_t now_ns, std::span<uint8_t> buf) noexcept;
  Opened reject(std::atomic<uint64_t>& counter) noexcept;
  // One signature check from the budget (kHellosPerS, in bursts); false when it is spent.
  bool takeVerifyToken(int64_t now_ns) noexcept;
  void installTx(uint64_t sid, const std::array<uint8_t, 32>& key) noexcept;
  // The session becomes current; the current one stays open for datagrams already in flight.
  void promote(const RxSession& rx, const std::array<uint8_t, 32>& tx_key, int64_t now_ns) noexcept;

  SecureRole role_;
  uint8_t channel_;
  IdentityKeys self_;
  PublicKey peer_;
  int64_t rekey_ns_;

  // Receive-thread state.
  RxSession current_, previous_;
  Pending pending_;
  int64_t last_authentic_ns_ = 0;
  double verify_tokens_ = 20.0;  // the budget of handshake signature checks
  int64_t tokens_ns_ = 0;
  int64_t confirmed_wall_ = 0;                        // responder: the current session's Hello time
  std::array<uint8_t, 32> confirmed_eph_{};           // responder: the current session's Hello key
  std::array<uint8_t, kHandshakeSize> last_reply_{};  // initiator: the current session's Reply
  // Initiator: added to the rekey silence from a Reply until the peer's first datagram under the
  // session it confirmed (the handshake's duration, at least one round trip).
  int64_t confirm_grace_ns_ = 0;

  std::array<TxSlot, 2> tx_;
  std::atomic<uint32_t> tx_active_{0};
  std::atomic<bool> established_{false};

  std::atomic<uint64_t> auth_rejected_{0}, replay_rejected_{0};
  std::atomic<uint64_t> sealed_{0}, unsealed_{0}, opened_{0};
  std::atomic<uint64_t> hellos_sent_{0}, replies_sent_{0}, hellos_rate_limited_{0};
  std::atomic<uint64_t> handshake_duplicates_{0}, hellos_stale_{0};
  std::atomic<uint64_t> sessions_{0};
};

}  // namespace tele::net
