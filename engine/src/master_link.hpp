// The master's control link to the slave (or the link emulator in front of it): the control
// socket, every datagram the slave sends (decoded, checked and handed to the stage that uses it),
// the heartbeats, the clock-sync pings and the e-stop request resent until the slave reports it
// applied.
//
//   MasterLink link(profile, io, {ft_ring, clock, vr, feed});
//   link.open(security);  // before start(): the socket, the peer, its keys
//   link.start();         // the first ping and heartbeat; io runs them and the receives
//   link.send(header, payload);  // any thread
//
// Threads: the receive handlers and timers run on the thread that runs `io` (the network-receive
// thread in multi mode, the single thread in single mode). send(), requestEStop() and the
// readers are for any thread: the socket's send is thread-safe, what the receive thread learns
// goes out through the sinks (a ring, mailboxes, VrSync's rings) and atomics.
#pragma once

#include <asio/io_context.hpp>
#include <atomic>
#include <memory>
#include <nlohmann/json.hpp>
#include "tele/net/timer.hpp"

#include "haptic_force.hpp"
#include "link_security.hpp"
#include "side_common.hpp"
#include "tele/engine/display_feed.hpp"
#include "tele/engine/ft_stream.hpp"
#include "tele/engine/vr_sync.hpp"
#include "tele/net/clock_sync.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele::detail {

class MasterLink {
 public:
  // Where what the slave sends goes.
  struct Sinks {
    SpscRing<FtArrival>& ft;              // FT samples newer than every one before: haptic loop
    Mailbox<net::ClockEstimate>& clock;   // the clock-sync estimate
    VrSync& vr;                           // motion reports and arm states
    DisplayFeed& feed;                    // arm states for the display; hand target read back
    Mailbox<net::EnergyMsg>& energy;      // the slave's port energies (tdpa): haptic loop
    Mailbox<net::ModelUpdateMsg>& model;  // the slave's surface estimate (local_model): haptic
  };

  MasterLink(const Profile& p, asio::io_context& io, const Sinks& sinks);

  // Opens the control channel on `transport` towards the peer and secures it. Before start().
  void open(net::Transport& transport, LinkSecurity& security);
  // Receives on `io`, sends the first ping and heartbeat (and arms their timers).
  void start();
  void close();

  // Sends one message in the caller's own sequence space. Any thread; real-time safe.
  bool send(const net::Header& h, const net::Payload& payload) noexcept;
  // Single mode, after the tick's command: the ping left for after it, if one is.
  void afterCommand();
  // The e-stop request: stands at once (estopActive()), sent now when `send_now` (the engine
  // runs) and resent with every heartbeat until the slave's safety state agrees. Any thread.
  // Returns the request's id.
  uint32_t requestEStop(bool engage, bool send_now);

  // Any thread.
  [[nodiscard]] const net::PeerAddress& peer() const noexcept { return peer_; }
  [[nodiscard]] uint16_t localPort() const { return channel_ ? channel_->localPort() : 0; }
  [[nodiscard]] uint64_t sendFailures() const { return channel_ ? channel_->sendFailures() : 0; }
  [[nodiscard]] int64_t lastHeardNs() const noexcept { return watch_.lastNs(); }
  [[nodiscard]] LinkState state(int64_t now_ns) const noexcept { return watch_.state(now_ns); }
  [[nodiscard]] const Mailbox<Pose>& slaveHand() const noexcept { return slave_hand_; }
  [[nodiscard]] bool cameraState(net::CameraStateMsg& out) const noexcept;
  [[nodiscard]] bool safetyState(net::SafetyStateMsg& out) const noexcept;
  // The e-stop requested here, or reported engaged by the slave.
  [[nodiscard]] bool estopActive() const noexcept;
  [[nodiscard]] bool estopRequested() const noexcept { return estop_requested_.load(); }
  // The slave's watchdog guards its resume (from its safety state).
  [[nodiscard]] bool resumeGuard() const noexcept { return resume_guard_.load(); }
  [[nodiscard]] const FtStreamAccounting& ftStream() const noexcept { return ft_stream_; }
  // {"ft_ring_overflow", "rejected", "link": {...}, "estop_requests", "estop_resends"}.
  [[nodiscard]] nlohmann::json json(int64_t now_ns) const;

 private:
  void onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from, int64_t t_ns);
  void onFtSample(const net::FtSampleMsg& s, int64_t t_ns);
  void sendHeartbeat();
  void sendPing();
  void sendPingNow();
  void sendFromNet(const net::Payload& payload, int64_t t_ns = 0);
  template <typename F>
  void arm(net::Timer& timer, double ms, F f);

  const Profile& p_;
  const bool single_;
  asio::io_context& io_;
  Sinks sinks_;
  std::unique_ptr<net::DatagramChannel> channel_;
  net::PeerAddress peer_;
  net::Timer heartbeat_timer_;
  net::Timer ping_timer_;

  // The receive thread's.
  net::ClockSync sync_;
  net::PingLedger pings_;
  uint64_t ping_count_ = 0;
  bool ping_after_command_ = false;  // single mode: the next ping leaves after the command
  uint32_t net_seq_ = 0;
  uint32_t last_seq_from_slave_ = 0;
  FtStreamAccounting ft_stream_;

  // Written by the receive thread, read by any.
  LinkWatch watch_;
  net::RejectCounters rejects_;
  Mailbox<Pose> slave_hand_;
  Mailbox<net::CameraStateMsg> camera_state_;
  Mailbox<net::SafetyStateMsg> safety_state_;
  std::atomic<bool> estop_reported_{false};  // the slave's newest safety state: engaged
  std::atomic<bool> resume_guard_{false};
  std::atomic<uint64_t> pongs_refused_{0};
  std::atomic<uint64_t> wrong_direction_{0};
  // local_model: the newest estimate handed over (receive thread), and the late ones dropped.
  net::EstimateOrder model_order_;
  std::atomic<uint64_t> model_updates_late_{0};
  std::atomic<uint64_t> unexpected_peer_{0};
  std::atomic<uint64_t> ft_ring_overflow_{0};
  std::atomic<uint64_t> estop_resends_{0};
  std::atomic<size_t> pings_in_flight_{0};

  // The e-stop request, from any thread.
  std::atomic<bool> estop_requested_{false};
  std::atomic<uint32_t> estop_request_id_{0};
  std::atomic<uint64_t> estop_requests_{0};
};

}  // namespace tele::detail
