#include "link_security.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "tele/core/error.hpp"

namespace tele::detail {

namespace {
// How long the master waits in silence before it opens a fresh session: twice the link
// timeout (a slave that restarted, or a link that was down), at least 200 ms; on the video
// channel, which may be quiet for a frame period, at least a second and 2.5 frame periods.
constexpr double kMinRekeyMs = 200.0, kMinVideoRekeyMs = 1000.0;
}  // namespace

LinkSecurity::LinkSecurity(const Profile& p, net::Role side) : side_(side) {
  if (p.security.insecure) {
    spdlog::warn(
        "INSECURE LINK (security.insecure / --insecure): datagrams are neither authenticated nor "
        "encrypted; anyone who can reach this side's ports can {}. Lab use only.",
        side == net::Role::kSlave ? "command the arm" : "forge the forces and the video");
    return;
  }
  if (p.security.key_dir.empty()) {
    throw ConfigError(
        "security.key_dir is not set: make keys with `tele-keygen DIR` and set "
        "security.key_dir=DIR, or pass --insecure (lab use only: anyone on the network can then "
        "command the arm)");
  }
  const bool master = side == net::Role::kMaster;
  const std::string dir = p.security.key_dir + "/";
  const net::IdentityKeys self =
      net::readSecretKeyFile(dir + (master ? "master.key" : "slave.key"));
  const net::PublicKey peer = net::readPublicKeyFile(dir + (master ? "slave.pub" : "master.pub"));
  const auto role = master ? net::SecureRole::kInitiator : net::SecureRole::kResponder;
  const double rekey_ms = std::max(2.0 * p.safety.link_timeout_ms, kMinRekeyMs);
  control_ = std::make_unique<net::SecureSession>(role, self, peer, rekey_ms, 0);
  const double video_rekey_ms =
      std::max({rekey_ms, kMinVideoRekeyMs, p.video.fps > 0 ? 2500.0 / p.video.fps : 0.0});
  video_ = std::make_unique<net::SecureSession>(role, self, peer, video_rekey_ms, 1);
}

net::SecureSession* LinkSecurity::session(Channel which) const noexcept {
  return which == Channel::kControl ? control_.get() : video_.get();
}

void LinkSecurity::secure(net::DatagramChannel& ch, Channel which, const net::PeerAddress& peer) {
  net::SecureSession* s = session(which);
  if (!s) return;
  ch.secure(*s, side_ == net::Role::kMaster ? peer : net::PeerAddress{});
}

uint64_t LinkSecurity::authRejected() const noexcept {
  return control_ ? control_->authRejected() + video_->authRejected() : 0;
}

uint64_t LinkSecurity::replayRejected() const noexcept {
  return control_ ? control_->replayRejected() + video_->replayRejected() : 0;
}

nlohmann::json LinkSecurity::metrics() const {
  nlohmann::json j = {{"mode", insecure() ? "insecure" : "secure"},
                      {"auth_rejected", authRejected()},
                      {"replay_rejected", replayRejected()}};
  if (control_) {
    j["control"] = control_->metrics();
    j["video"] = video_->metrics();
  }
  return j;
}

}  // namespace tele::detail
