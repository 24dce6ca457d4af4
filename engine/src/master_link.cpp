#include "master_link.hpp"

#include "tele/core/counter.hpp"

namespace tele::detail {

MasterLink::MasterLink(const Profile& p, asio::io_context& io, const Sinks& sinks)
    : p_(p),
      single_(p.threading.mode == ThreadingMode::kSingle),
      io_(io),
      sinks_(sinks),
      heartbeat_timer_(io),
      ping_timer_(io),
      ft_stream_(msToNs(p.safety.link_timeout_ms)),
      watch_(p.safety.link_timeout_ms) {}

void MasterLink::open(net::Transport& transport, LinkSecurity& security) {
  // Commands and video hellos go to the link emulator when it is in the path, else to the slave.
  peer_ = p_.link.enabled ? net::resolvePeer(p_.link.host, p_.link.master_port, "link")
                          : net::resolvePeer(p_.net.slave_host, p_.net.slave_control_port, "slave");
  channel_ = transport.open(io_, p_.net.master_host, p_.net.master_control_port, "master control");
  security.secure(*channel_, LinkSecurity::Channel::kControl, peer_);
}

void MasterLink::start() {
  channel_->startReceiving([this](std::span<const uint8_t> d, const net::PeerAddress& from,
                                  int64_t t) { onDatagram(d, from, t); });
  sendPing();
  sendHeartbeat();
}

void MasterLink::close() {
  if (channel_) channel_->close();
}

bool MasterLink::send(const net::Header& h, const net::Payload& payload) noexcept {
  std::array<uint8_t, net::kMaxDatagram> buf;
  const size_t n = net::encode(h, payload, buf);
  return channel_->sendTo({buf.data(), n}, peer_);
}

uint32_t MasterLink::requestEStop(bool engage, bool send_now) {
  // The request stands from now: the haptic loop stops commanding at once, whatever the network.
  estop_requested_.store(engage, std::memory_order_release);
  const uint32_t id = estop_request_id_.fetch_add(1, std::memory_order_acq_rel) + 1;
  estop_requests_.fetch_add(1, std::memory_order_relaxed);
  // Its own sequence space, as for camera controls; the heartbeat resends until applied.
  if (send_now) {
    (void)send(net::Header{net::MsgType::kEStop, id, nowNs()},
               net::EStopMsg{engage ? net::EStopAction::kEngage : net::EStopAction::kClear, id});
  }
  return id;
}

bool MasterLink::cameraState(net::CameraStateMsg& out) const noexcept {
  return camera_state_.version() != 0 && camera_state_.read(out);
}

bool MasterLink::safetyState(net::SafetyStateMsg& out) const noexcept {
  return safety_state_.version() != 0 && safety_state_.read(out);
}

bool MasterLink::estopActive() const noexcept {
  return estop_requested_.load(std::memory_order_relaxed) ||
         estop_reported_.load(std::memory_order_relaxed);
}

void MasterLink::onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from,
                            int64_t t_ns) {
  net::Message m;
  if (!decodeFromPeer(d, from, peer_, rejects_, unexpected_peer_, m)) return;
  watch_.heard(t_ns);
  if (const auto* s = std::get_if<net::FtSampleMsg>(&m.payload)) {
    onFtSample(*s, t_ns);
  } else if (const auto* pong = std::get_if<net::ClockPongMsg>(&m.payload)) {
    // Only the answer to a ping we sent counts, once.
    if (pings_.answered(pong->ping_id, pong->t1_ns) &&
        sync_.addSample(pong->t1_ns, pong->t2_ns, pong->t3_ns, t_ns)) {
      sinks_.clock.write(sync_.estimate());
    } else {
      bump(pongs_refused_);
    }
    pings_in_flight_.store(pings_.inFlight(), std::memory_order_relaxed);
  } else if (const auto* hb = std::get_if<net::HeartbeatMsg>(&m.payload);
             hb && hb->role == net::Role::kSlave) {
    slave_hand_.write(hb->X_base_hand);
    last_seq_from_slave_ = m.header.seq;
  } else if (const auto* cs = std::get_if<net::CameraStateMsg>(&m.payload)) {
    camera_state_.write(*cs);
  } else if (const auto* mr = std::get_if<net::MotionReportMsg>(&m.payload)) {
    sinks_.vr.motionReport(*mr);
  } else if (const auto* as = std::get_if<net::ArmStateMsg>(&m.payload)) {
    sinks_.vr.armState(*as);
    sinks_.feed.arm_state.write(*as);
  } else if (const auto* e = std::get_if<net::EnergyMsg>(&m.payload)) {
    sinks_.energy.write(*e);
  } else if (const auto* mu = std::get_if<net::ModelUpdateMsg>(&m.payload)) {
    // Only an estimate newer than the last handed over (or a restarted slave's, far behind)
    // replaces it: the mailbox keeps one, and a late one must not overwrite a newer.
    if (model_order_.admit(mu->estimate_seq)) {
      sinks_.model.write(*mu);
    } else {
      bump(model_updates_late_);
    }
  } else if (const auto* ss = std::get_if<net::SafetyStateMsg>(&m.payload)) {
    safety_state_.write(*ss);
    estop_reported_.store(ss->estop_engaged, std::memory_order_relaxed);
    resume_guard_.store(ss->resume_guard, std::memory_order_relaxed);
  } else {
    bump(wrong_direction_);
  }
}

// Only samples newer than every one before reach the haptic loop (FtStreamAccounting).
void MasterLink::onFtSample(const net::FtSampleMsg& s, int64_t t_ns) {
  if (!ft_stream_.accept(s.sample_index, t_ns)) return;
  if (!sinks_.ft.tryPush(FtArrival{s, t_ns, single_ ? t_ns : nowNs()})) bump(ft_ring_overflow_);
}

void MasterLink::sendHeartbeat() {
  net::HeartbeatMsg hb{net::Role::kMaster, last_seq_from_slave_, Pose{}};
  Pose target;
  if (sinks_.feed.hand_target.read(target)) hb.X_base_hand = target;
  sendFromNet(hb);
  // The e-stop request again, until the slave reports it applied (UDP may lose either).
  const uint32_t id = estop_request_id_.load(std::memory_order_acquire);
  net::SafetyStateMsg ss;
  const bool reported = safetyState(ss);
  const bool wanted = estop_requested_.load(std::memory_order_acquire);
  if (id != 0 && (!reported || ss.last_estop_id != id || ss.estop_engaged != wanted)) {
    sendFromNet(net::EStopMsg{wanted ? net::EStopAction::kEngage : net::EStopAction::kClear, id});
    bump(estop_resends_);
  }
  arm(heartbeat_timer_, p_.net.heartbeat_ms, [this] { sendHeartbeat(); });
}

// In single mode every other ping leaves after the tick's command rather than before it. Under an
// order-keeping jitter a datagram is held behind the one sent just before it: a ping always sent
// a whole period after the last command would be held less than the slave's pongs are behind its
// FT samples (sent at any moment, half a period after one on average), and clock sync would read
// the difference as an offset (about -0.2 ms at 2 ms jitter). Alternating gives the pings that
// half period on average too, as the network thread's pings in multi mode have.
void MasterLink::sendPing() {
  if (single_ && (ping_count_++ % 2) == 1) {
    ping_after_command_ = true;
  } else {
    sendPingNow();
  }
  // Ping fast until the filter window is full, then at the configured period.
  const double next_ms = sync_.estimate().samples < net::ClockSync::kWindow
                             ? std::min(20.0, p_.net.clock_sync_ms)
                             : p_.net.clock_sync_ms;
  arm(ping_timer_, next_ms, [this] { sendPing(); });
}

void MasterLink::afterCommand() {
  if (!ping_after_command_) return;
  ping_after_command_ = false;
  sendPingNow();
}

void MasterLink::sendPingNow() {
  const int64_t t1 = nowNs();
  sendFromNet(net::ClockPingMsg{pings_.sent(t1), t1}, t1);
  pings_in_flight_.store(pings_.inFlight(), std::memory_order_relaxed);
}

void MasterLink::sendFromNet(const net::Payload& payload, int64_t t_ns) {
  (void)send(net::Header{net::typeOf(payload), ++net_seq_, t_ns ? t_ns : nowNs()}, payload);
}

template <typename F>
void MasterLink::arm(net::Timer& timer, double ms, F f) {
  timer.expires_after(std::chrono::nanoseconds(msToNs(ms)));
  timer.async_wait([f](asio::error_code ec) {
    if (!ec) f();
  });
}

nlohmann::json MasterLink::json(int64_t now_ns) const {
  net::ClockEstimate ce;
  const bool synced = sinks_.clock.read(ce) && ce.valid;
  return {{"ft_ring_overflow", ft_ring_overflow_.load()},
          {"estop_requests", estop_requests_.load()},
          {"estop_resends", estop_resends_.load()},
          {"model_updates_late", model_updates_late_.load()},
          {"rejected", rejectsJson(rejects_, wrong_direction_.load(), unexpected_peer_.load(),
                                   ft_stream_.outOfOrder())},
          {"link",
           {{"state", enumName(watch_.state(now_ns))},
            {"rtt_ms", synced ? nsToMs(ce.rtt_ns) : 0.0},
            {"rtt_last_ms", synced ? nsToMs(ce.rtt_last_ns) : 0.0},
            {"clock_offset_ms", synced ? nsToMs(ce.offset_ns) : 0.0},
            {"clock_samples", synced ? ce.samples : 0},
            {"clock_synced", synced},
            {"pongs_refused", pongs_refused_.load()},
            {"pings_in_flight", pings_in_flight_.load()}}}};
}

}  // namespace tele::detail
