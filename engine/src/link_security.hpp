// The link security of one side, from the profile: a session per channel (control and video),
// keys from security.key_dir, or nothing at all with security.insecure. Built with the engine and
// wired to the channels by start(); the sessions then seal and open on the channels' threads,
// and their counts (metrics()) are atomics any thread reads.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>

#include "tele/config/profile.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/net/wire.hpp"

namespace tele::detail {

class LinkSecurity {
 public:
  enum class Channel : uint8_t { kControl, kVideo };

  // Reads this side's secret key and the peer's public key from security.key_dir. Throws
  // tele::ConfigError (no key_dir, a missing, malformed or group/other-readable key file).
  LinkSecurity(const Profile& p, net::Role side);

  // Secures `ch` with the channel's session (the master initiates, towards `peer`); nothing
  // when insecure.
  void secure(net::DatagramChannel& ch, Channel which, const net::PeerAddress& peer = {});
  // The channel's session, or nullptr when insecure.
  [[nodiscard]] net::SecureSession* session(Channel which) const noexcept;

  [[nodiscard]] bool insecure() const noexcept { return !control_; }
  [[nodiscard]] uint64_t authRejected() const noexcept;
  [[nodiscard]] uint64_t replayRejected() const noexcept;
  // {"mode", "auth_rejected", "replay_rejected", "control": {...}, "video": {...}}.
  [[nodiscard]] nlohmann::json metrics() const;

 private:
  net::Role side_;
  std::unique_ptr<net::SecureSession> control_, video_;
};

}  // namespace tele::detail
