#include "tele/engine/master_engine.hpp"

#include <asio/steady_timer.hpp>
#include <cmath>
#include <future>
#include <thread>

#include "link_security.hpp"
#include "master_video.hpp"
#include "side_common.hpp"
#include "tele/core/error.hpp"
#include "tele/core/force_mapping.hpp"
#include "tele/core/histogram.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/teleop_mapping.hpp"
#include "tele/core/version.hpp"
#include "tele/engine/command_gate.hpp"
#include "tele/engine/phase_aligner.hpp"
#include "tele/engine/sim_setup.hpp"
#include "tele/engine/vr_sync.hpp"
#include "tele/net/clock_sync.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/rt_log.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele {

namespace {

using detail::bump;

struct FtArrival {
  net::FtSampleMsg sample;
  int64_t arrival_ns = 0;  // master clock, when the kernel received the datagram
  // When the haptic loop could first take it: in multi mode when the receive thread handed it
  // over (its wake-up and decryption after the arrival), in single mode the arrival (the loop
  // reads the socket itself). The tick's phase is aligned to this.
  int64_t ready_ns = 0;
};

TeleopParams teleopParams(const Profile& p) {
  return TeleopParams{p.master.position_scale, deviceInBase(p), p.master.map_orientation};
}

ForceMappingParams forceParams(const Profile& p, double device_max_N) {
  return ForceMappingParams{p.master.force_scale, std::min(p.master.max_force_N, device_max_N),
                            p.master.max_force_rate_N_per_s, deviceInBase(p)};
}

}  // namespace

struct MasterEngine::Impl {
  Impl(const Profile& profile, HapticDevice& device)
      : p(profile),
        dev(device),
        period_ns(static_cast<int64_t>(std::llround(1e9 / profile.master.haptic_rate_hz))),
        single(profile.threading.mode == "single"),
        render_every(std::max<uint64_t>(
            1, static_cast<uint64_t>(
                   std::llround(profile.master.haptic_rate_hz / profile.video.render_hz)))),
        gate(parseSyncMode(profile.sync.mode), profile.sync.deadband_mm * 1e-3),
        vr(profile, clock),
        mapping(teleopParams(profile), Pose{}),
        fmap(forceParams(profile, device.maxForceN())),
        aligner(period_ns, static_cast<int64_t>(profile.master.phase_margin_us * 1e3),
                profile.master.phase_align),
        link(profile.safety.link_timeout_ms),
        security(profile, net::Role::kMaster) {
    if (p.video.enabled) video = std::make_unique<detail::MasterVideo>(p, clock, feed.shown_hand);
  }

  // ---- single-thread mode --------------------------------------------------------------------

  // Everything on one thread in arrival order: receive (both sockets, timers), the haptic servo,
  // then decode (one time slice, or the whole frame) and render when due. Only the servo is a
  // real-time section: Asio's poll locks and libjpeg allocates.
  int64_t singleTick(const TickInfo& t) noexcept {
    setRealtimeSection(false);
    io.poll();
    setRealtimeSection(true);
    const int64_t shift = hapticTick(t);
    setRealtimeSection(false);
    if (ping_after_command) {
      ping_after_command = false;
      sendPingNow();
    }
    if (video) {
      const int slice_us = p.threading.time_slice_us;
      (void)video->decodeStep(slice_us > 0 ? nowNs() + int64_t{slice_us} * 1000 : INT64_MAX);
    }
    if (t.index % render_every == 0) renderTick();
    setRealtimeSection(true);
    return shift;
  }

  // The render stage: the VR arm's displayed pose for this frame, then the video composition.
  // Real-time safe.
  void renderTick() noexcept {
    Pose shown;
    if (vr.step(nowNs(), shown)) feed.shown_hand.write(shown);
    if (video) video->renderTick();
  }

  // ---- haptic thread (real-time) -------------------------------------------------------------

  // One servo tick: device in, command out, newest FT sample rendered. Real-time safe.
  int64_t hapticTick(const TickInfo& t) noexcept {
    const int64_t now = t.wake_ns;
    const HapticSample hs = dev.read(now);

    // Link down (nothing valid from the slave for the link timeout): drop the anchor, so that
    // commands resume only from the pose the slave reports once it is back.
    const int64_t timeout_ns = msToNs(p.safety.link_timeout_ms);
    if (anchored && now - link.lastNs() > timeout_ns) {
      anchored = false;
      anchor_version = slave_hand.version();
      bump(reanchors);
      rtlog.warn("link down: nothing from the slave for {:.1f} ms; re-anchoring when it is back",
                 nsToMs(now - link.lastNs()));
    }
    // The slave's watchdog held the arm, though we may never have seen the link go (only our
    // datagrams were lost): while it guards its resume, the anchor follows the hand it reports,
    // so that the commands it gets once it hears us again start from where the arm is held.
    const bool guard = slave_resume_guard.load(std::memory_order_relaxed);
    if (guard && !guarded) bump(slave_resume_guards);
    guarded = guard;
    if (guard && anchored && slave_hand.version() != anchored_version) {
      anchored = false;
      anchor_version = anchored_version;
    }
    // The e-stop (asked for here, or reported engaged by the slave) sends nothing: the anchor
    // goes too, so that once it is cleared the arm is not sent to where the stylus went.
    const bool estop = estop_requested.load(std::memory_order_relaxed) ||
                       estop_reported.load(std::memory_order_relaxed);
    if (estop && anchored) {
      anchored = false;
      anchor_version = slave_hand.version();
    }
    // The mapping anchors to the hand pose the slave reports, so the arm never jumps.
    if (!anchored && !estop && slave_hand.version() != anchor_version) {
      Pose hand;
      anchored_version = slave_hand.version();
      if (slave_hand.read(hand)) {
        mapping.reanchor(hand);
        gate.reset(hand);
        vr.resync();
        anchored = true;
      }
    }
    if (anchored) {
      const Pose target = mapping.update(hs.X_device_stylus, hs.buttons);
      feed.hand_target.write(target);
      if (t.index % static_cast<uint64_t>(p.master.command_divider) == 0) {
        commandTick(target, hs.buttons, now);
      }
    }

    // Take every sample that arrived since the last tick; only the newest is rendered.
    bool fresh = false;
    FtArrival a;
    std::array<int64_t, 64> sensed_ns;  // of every sample taken, for the delay histogram
    size_t taken = 0;
    while (ft_ring.tryPop(a)) {
      if (fresh) bump(ft_superseded);
      aligner.taken(t.deadline_ns, a.ready_ns, a.sample.sensed_ns);
      newest = a;
      fresh = true;
      if (taken < sensed_ns.size()) {
        sensed_ns[taken++] = a.sample.sensed_ns;
      } else {
        bump(ft_delay_unrecorded);
      }
    }
    if (fresh) {
      have_sample = true;
      fading = false;
    }
    // A sample older than safety.ft_stale_ms is no longer the robot's state: fade it out, at
    // the rate limit or faster, so that the force is zero within kFtFadeS.
    const int64_t stale_ns = msToNs(p.safety.ft_stale_ms);
    if (have_sample && now - newest.arrival_ns > stale_ns) {
      have_sample = false;
      fading = true;
      stale_at_ns = newest.arrival_ns + stale_ns;
      fade_rate_N_per_s = fmap.last().norm() / kFtFadeS;
      bump(ft_stale_fades);
      rtlog.warn("FT stream stale ({:.1f} ms since the newest sample): force fading out",
                 nsToMs(now - newest.arrival_ns));
    }

    // Keep re-mapping the newest sample so the rate limit ramps towards it (also in after a
    // loss of the link: the force comes back at the rate limit).
    const double dt_s = static_cast<double>(period_ns) * 1e-9;
    const uint64_t clamps = fmap.clampCount();
    const uint64_t limited = fmap.rateLimitCount();
    const Vec3 f = have_sample ? fmap.map(newest.sample.w_sensor, newest.sample.R_base_sensor, dt_s)
                               : fmap.fadeToZero(dt_s, fade_rate_N_per_s);
    dev.writeForce(f, now);
    const int64_t t_written = nowNs();
    // The fade's length, from the moment the sample went stale to the zero force written.
    if (fading && f.isZero()) {
      fading = false;
      fade_ns.record(t_written - stale_at_ns);
    }
    // The safety limits on the force: the first tick of each run of clamps and of rate limits
    // (a run ends after kLogQuietTicks without one) is logged; every tick is counted.
    if (fmap.clampCount() != clamps) {
      if (unclamped_ticks >= kLogQuietTicks) {
        rtlog.warn("force clamped to {:.2f} N (master.max_force_N or the device)", f.norm());
      }
      unclamped_ticks = 0;
    } else if (unclamped_ticks < kLogQuietTicks) {
      ++unclamped_ticks;
    }
    if (fmap.rateLimitCount() != limited && have_sample) {
      if (unlimited_ticks >= kLogQuietTicks) {
        rtlog.info("force rate limited to {:.0f} N/s", p.master.max_force_rate_N_per_s);
      }
      unlimited_ticks = 0;
    } else if (unlimited_ticks < kLogQuietTicks) {
      ++unlimited_ticks;
    }
    // The largest tick-to-tick step outside fades shows the rate limit held.
    if (have_sample) {
      const double step = (f - f_prev).norm();
      if (step > force_step_max_N.load(std::memory_order_relaxed)) {
        force_step_max_N.store(step, std::memory_order_relaxed);
      }
    }
    f_prev = f;

    // FT delay of every sample taken: sensing (slave clock, translated) to the moment the force
    // of it, or of a newer sample, was written. A sample that waited behind other work counts
    // with its whole wait even when a newer one superseded it.
    if (fresh) {
      net::ClockEstimate ce;
      live.ft_delay_valid = clock.read(ce) && ce.valid;
      if (live.ft_delay_valid) {
        for (size_t i = 0; i < taken; ++i)
          ft_delay_ns.record(t_written - (sensed_ns[i] - ce.offset_ns));
        newest_sensed_master_ns.store(newest.sample.sensed_ns - ce.offset_ns,
                                      std::memory_order_relaxed);
        live.ft_delay_ms = nsToMs(t_written - (newest.sample.sensed_ns - ce.offset_ns));
      } else {
        bump(ft_unsynced);
      }
      live.ft_force_base_N = newest.sample.R_base_sensor * newest.sample.w_sensor.force_N;
      ++live.samples;
    }
    // Every tick: the force rendered now, faded or not, for the display.
    live.force_device_N = f;
    live.written_ns = t_written;
    feed.haptic.write(live);
    for (int i = 0; i < 3; ++i)
      force_N[static_cast<size_t>(i)].store(f[i], std::memory_order_relaxed);
    const double magnitude = f.norm();
    if (magnitude > peak_force_N.load(std::memory_order_relaxed)) {
      peak_force_N.store(magnitude, std::memory_order_relaxed);
    }
    return aligner.onTick();
  }

  // The sync mode's gate decides what goes out; the display stage hears of every command sent.
  // Real-time safe.
  void commandTick(const Pose& target, uint32_t buttons, int64_t now) noexcept {
    const CommandGate::Decision d = gate.onTick(target, now, vr.outcomeSeq());
    if (d.send) {
      const int64_t sent_ns = nowNs();
      const uint32_t flags = d.gated ? net::kCommandReportResult : 0;
      if (!sendCommand(d.target, buttons, flags, sent_ns)) {
        // Not on its way (a full socket buffer): blocking tries again next tick.
        vr.setBusy(gate.busy());
        if (d.gated) gate.unsent(d);
        return;
      }
      vr.commandSent(command_seq, sent_ns, d.target, d.changed);
      if (d.gated) {
        // Busy until the outcome; a lost report ends it after the predicted round trip and
        // motion plus sync.blocking_timeout_ms.
        net::ClockEstimate ce;
        const int64_t rtt = clock.read(ce) && ce.valid ? ce.rtt_ns : 0;
        const double L_mm = (d.target.p - d.from.p).norm() * 1e3;
        gate.sent(command_seq, sent_ns + rtt + sToNs(vr.model().timeS(L_mm)) +
                                   msToNs(p.sync.blocking_timeout_ms));
        bump(commands_gated);
      }
    }
    vr.setBusy(gate.busy());
    commands_refused.store(gate.refused(), std::memory_order_relaxed);
    gate_timeouts.store(gate.timeouts(), std::memory_order_relaxed);
  }

  bool sendCommand(const Pose& target, uint32_t buttons, uint32_t flags, int64_t sent_ns) noexcept {
    std::array<uint8_t, net::kMaxDatagram> buf;
    const net::Header h{net::MsgType::kCommand, ++command_seq, sent_ns};
    const size_t n = net::encode(h, net::CommandMsg{target, buttons, flags}, buf);
    if (channel->sendTo({buf.data(), n}, peer)) {
      bump(commands_sent);
      return true;
    }
    if (command_fail_logged++ == 0) rtlog.warn("command send failed (seq {})", command_seq);
    return false;
  }

  // ---- network-receive thread ----------------------------------------------------------------

  void onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from, int64_t t_ns) {
    net::Message m;
    const net::DecodeError e = net::decode(d, m);
    if (e != net::DecodeError::kOk) {
      rejects.count(e);
      return;
    }
    if (!(from == peer)) {
      bump(unexpected_peer);
      return;
    }
    link.heard(t_ns);
    if (const auto* s = std::get_if<net::FtSampleMsg>(&m.payload)) {
      onFtSample(*s, t_ns);
    } else if (const auto* pong = std::get_if<net::ClockPongMsg>(&m.payload)) {
      // Only the answer to a ping we sent counts, once.
      if (pings.answered(pong->ping_id, pong->t1_ns) &&
          sync.addSample(pong->t1_ns, pong->t2_ns, pong->t3_ns, t_ns)) {
        clock.write(sync.estimate());
      } else {
        bump(pongs_refused);
      }
    } else if (const auto* hb = std::get_if<net::HeartbeatMsg>(&m.payload);
               hb && hb->role == net::Role::kSlave) {
      slave_hand.write(hb->X_base_hand);
      last_seq_from_slave = m.header.seq;
    } else if (const auto* cs = std::get_if<net::CameraStateMsg>(&m.payload)) {
      camera_state.write(*cs);
    } else if (const auto* mr = std::get_if<net::MotionReportMsg>(&m.payload)) {
      vr.motionReport(*mr);
    } else if (const auto* as = std::get_if<net::ArmStateMsg>(&m.payload)) {
      vr.armState(*as);
      feed.arm_state.write(*as);
    } else if (const auto* ss = std::get_if<net::SafetyStateMsg>(&m.payload)) {
      safety_state.write(*ss);
      estop_reported.store(ss->estop_engaged, std::memory_order_relaxed);
      slave_resume_guard.store(ss->resume_guard, std::memory_order_relaxed);
    } else {
      bump(wrong_direction);
    }
  }

  // Only samples newer than every one before reach the haptic loop. An older index after a
  // silence of the link timeout starts a new stream (the slave restarted).
  void onFtSample(const net::FtSampleMsg& s, int64_t t_ns) {
    if (ft_have_first && s.sample_index <= ft_highest) {
      if (t_ns - ft_last_accept_ns <= msToNs(p.safety.link_timeout_ms)) {
        bump(ft_out_of_order);
        return;
      }
      ft_lost_before += ft_highest - ft_first + 1 - ft_accepted_stream;
      ft_have_first = false;
      bump(ft_stream_resets);
    }
    if (!ft_have_first) {
      ft_first = s.sample_index;
      ft_accepted_stream = 0;
      ft_have_first = true;
    }
    ft_highest = s.sample_index;
    ft_last_accept_ns = t_ns;
    ++ft_accepted_stream;
    bump(ft_accepted);
    ft_lost.store(ft_lost_before + (ft_highest - ft_first + 1 - ft_accepted_stream),
                  std::memory_order_relaxed);
    if (!ft_ring.tryPush(FtArrival{s, t_ns, single ? t_ns : nowNs()})) bump(ft_ring_overflow);
  }

  void sendHeartbeat() {
    net::HeartbeatMsg hb{net::Role::kMaster, last_seq_from_slave, Pose{}};
    Pose target;
    if (feed.hand_target.read(target)) hb.X_base_hand = target;
    sendFromNet(hb);
    // The e-stop request again, until the slave reports it applied (UDP may lose either).
    const uint32_t id = estop_request_id.load(std::memory_order_acquire);
    net::SafetyStateMsg ss;
    const bool reported = safety_state.version() != 0 && safety_state.read(ss);
    const bool wanted = estop_requested.load(std::memory_order_acquire);
    if (id != 0 && (!reported || ss.last_estop_id != id || ss.estop_engaged != wanted)) {
      sendFromNet(net::EStopMsg{wanted ? net::EStopAction::kEngage : net::EStopAction::kClear, id});
      bump(estop_resends);
    }
    arm(heartbeat_timer, p.net.heartbeat_ms, [this] { sendHeartbeat(); });
  }

  // In single mode every other ping leaves after the tick's command rather than before it.
  // Under an order-keeping jitter a datagram is held behind the one sent just before it: a ping
  // always sent a whole period after the last command would be held less than the slave's pongs
  // are behind its FT samples (sent at any moment, half a period after one on average), and clock
  // sync would read the difference as an offset (about -0.2 ms at 2 ms jitter). Alternating gives
  // the pings that half period on average too, as the network thread's pings in multi mode have.
  void sendPing() {
    if (single && (ping_count++ % 2) == 1) {
      ping_after_command = true;
    } else {
      sendPingNow();
    }
    // Ping fast until the filter window is full, then at the configured period.
    const double next_ms = sync.estimate().samples < net::ClockSync::kWindow
                               ? std::min(20.0, p.net.clock_sync_ms)
                               : p.net.clock_sync_ms;
    arm(ping_timer, next_ms, [this] { sendPing(); });
  }

  void sendPingNow() {
    const int64_t t1 = nowNs();
    sendFromNet(net::ClockPingMsg{pings.sent(t1), t1}, t1);
  }

  void sendFromNet(const net::Payload& payload, int64_t t_ns = 0) {
    std::array<uint8_t, net::kMaxDatagram> buf;
    const net::Header h{net::typeOf(payload), ++net_seq, t_ns ? t_ns : nowNs()};
    const size_t n = net::encode(h, payload, buf);
    channel->sendTo({buf.data(), n}, peer);
  }

  template <typename F>
  void arm(asio::steady_timer& timer, double ms, F f) {
    timer.expires_after(std::chrono::nanoseconds(msToNs(ms)));
    timer.async_wait([f](asio::error_code ec) {
      if (!ec) f();
    });
  }

  // ---- state ---------------------------------------------------------------------------------

  // A stale FT stream's force is zero within this long (s) of going stale, whatever the rate
  // limit: 7 ms of fade leaves the tick that notices and the scheduler room within 10 ms.
  static constexpr double kFtFadeS = 0.007;
  // A run of force clamps (or rate limits) is logged once; it ends after this many ticks free of
  // them.
  static constexpr uint32_t kLogQuietTicks = 500;

  Profile p;
  HapticDevice& dev;
  int64_t period_ns;
  asio::io_context io;
  std::unique_ptr<net::UdpChannel> channel;
  net::PeerAddress peer;
  asio::steady_timer heartbeat_timer{io};
  asio::steady_timer ping_timer{io};
  uint64_t ping_count = 0;          // net thread
  bool ping_after_command = false;  // single mode: the next ping leaves after the command
  std::thread net_thread;
  std::unique_ptr<PeriodicThread> haptic;
  bool single;
  uint64_t render_every;  // single mode: render every this many haptic ticks
  std::vector<int> cpus;
  detail::ProcessCpu cpu;

  // The VR arm's synchronisation: the gate in the haptic thread, the display in the render stage.
  CommandGate gate;
  VrSync vr;
  std::atomic<uint64_t> commands_gated{0};
  std::atomic<uint64_t> commands_refused{0};
  std::atomic<uint64_t> gate_timeouts{0};

  // Video path (video.enabled): in multi mode on its own receive, decode and render threads.
  // video_io first: the video stage's socket and timer must go before their io_context.
  asio::io_context video_io;
  std::unique_ptr<detail::MasterVideo> video;
  std::thread video_thread;
  std::thread decode_thread;
  std::unique_ptr<PeriodicThread> render;
  Mailbox<net::CameraStateMsg> camera_state;
  std::atomic<uint32_t> camera_control_id{0};
  RtLog rtlog;
  RtLogDrain drain;
  bool memory_locked = false;
  std::unique_ptr<CpuLatencyRequest> cpu_latency;
  bool started = false;
  int64_t t_start_ns = 0;
  int64_t t_stop_ns = 0;

  // Hand-offs between the threads; what a display reads (poses, frames, live values) in feed.
  DisplayFeed feed;
  SpscRing<FtArrival> ft_ring{1024};
  Mailbox<net::ClockEstimate> clock;
  Mailbox<Pose> slave_hand;

  // Haptic-thread state.
  TeleopMapping mapping;
  ForceMapping fmap;
  PhaseAligner aligner;
  bool anchored = false;
  uint64_t anchor_version = 0;    // slave_hand version the anchor waits to change from
  uint64_t anchored_version = 0;  // slave_hand version the current anchor was taken at
  bool guarded = false;           // the slave's resume guard, as last seen by the haptic loop
  bool have_sample = false;
  FtArrival newest;
  uint32_t command_seq = 0;
  uint64_t command_fail_logged = 0;
  Histogram ft_delay_ns;
  std::atomic<uint64_t> commands_sent{0};
  std::atomic<uint64_t> ft_superseded{0};
  std::atomic<uint64_t> ft_delay_unrecorded{0};
  std::atomic<uint64_t> ft_unsynced{0};
  std::atomic<uint64_t> ft_stale_fades{0};
  std::atomic<uint64_t> reanchors{0};
  std::atomic<bool> slave_resume_guard{false};   // the slave's word, from its safety state
  std::atomic<uint64_t> slave_resume_guards{0};  // times the haptic loop saw the guard go up
  bool fading = false;                           // a stale sample's force is fading out
  int64_t stale_at_ns = 0;                       // when the newest sample went stale
  double fade_rate_N_per_s = 0.0;  // the fade's minimum rate (kFtFadeS from its start)
  Histogram fade_ns;               // stale to zero force written
  // Ticks since the force was last clamped, and rate-limited (saturating at kLogQuietTicks).
  uint32_t unclamped_ticks = kLogQuietTicks;
  uint32_t unlimited_ticks = kLogQuietTicks;
  Vec3 f_prev = Vec3::Zero();                 // the force written at the previous tick
  std::atomic<double> force_step_max_N{0.0};  // largest tick-to-tick step outside fades
  std::atomic<int64_t> newest_sensed_master_ns{0};
  HapticLive live;  // what the display reads of this loop, rewritten every tick
  std::array<std::atomic<double>, 3> force_N{};
  std::atomic<double> peak_force_N{0.0};

  // The e-stop: requested by any thread (requestEStop), resent by the receive thread until the
  // slave's safety state agrees.
  std::atomic<bool> estop_requested{false};
  std::atomic<uint32_t> estop_request_id{0};
  std::atomic<uint64_t> estop_requests{0};
  std::atomic<uint64_t> estop_resends{0};
  std::atomic<bool> estop_reported{false};  // the slave's newest safety state: engaged
  Mailbox<net::SafetyStateMsg> safety_state;

  // Receive-thread state.
  net::ClockSync sync;
  net::RejectCounters rejects;
  detail::LinkWatch link;
  detail::LinkSecurity security;
  uint32_t net_seq = 0;
  net::PingLedger pings;
  std::atomic<uint64_t> pongs_refused{0};
  uint32_t last_seq_from_slave = 0;
  std::atomic<uint64_t> wrong_direction{0};
  std::atomic<uint64_t> unexpected_peer{0};
  bool ft_have_first = false;
  uint64_t ft_first = 0;
  uint64_t ft_highest = 0;
  uint64_t ft_accepted_stream = 0;
  uint64_t ft_lost_before = 0;
  int64_t ft_last_accept_ns = 0;
  std::atomic<uint64_t> ft_stream_resets{0};
  std::atomic<uint64_t> ft_accepted{0};
  std::atomic<uint64_t> ft_lost{0};
  std::atomic<uint64_t> ft_out_of_order{0};
  std::atomic<uint64_t> ft_ring_overflow{0};

  // Status window.
  HistogramSnapshot status_snap;
  HistogramSnapshot status_video_snap;
};

MasterEngine::MasterEngine(const Profile& profile, HapticDevice& device)
    : impl_(std::make_unique<Impl>(profile, device)) {}

MasterEngine::~MasterEngine() {
  stop();
}

void MasterEngine::start() {
  Impl& m = *impl_;
  if (m.started) return;
  if (m.t_start_ns != 0) throw Error("MasterEngine runs once: construct a new one to start again");
  const Profile& p = m.p;
  const ThreadingConfig& th = p.threading;
  m.cpus = effectiveCpus(p, "master");

  // Where commands and video hellos go: the link emulator when it is in the path, else the
  // slave itself.
  m.peer = p.link.enabled ? net::resolvePeer(p.link.host, p.link.master_port, "link")
                          : net::resolvePeer(p.net.slave_host, p.net.slave_control_port, "slave");
  m.channel = std::make_unique<net::UdpChannel>(m.io, p.net.master_host, p.net.master_control_port,
                                                "master control");
  m.security.secure(*m.channel, detail::LinkSecurity::Channel::kControl, m.peer);
  if (m.video) {
    const net::PeerAddress video_peer =
        p.link.enabled ? net::resolvePeer(p.link.host, p.link.master_video_port, "link video")
                       : net::resolvePeer(p.net.slave_host, p.net.slave_video_port, "slave video");
    // Single mode: the video socket is polled by the one thread, with the control socket.
    m.video->open(m.single ? m.io : m.video_io, video_peer,
                  m.security.session(detail::LinkSecurity::Channel::kVideo));
  }
  if (p.realtime.lock_memory) m.memory_locked = lockProcessMemory(p.realtime.enforce);
  if (p.realtime.cpu_dma_latency_us >= 0) {
    m.cpu_latency =
        std::make_unique<CpuLatencyRequest>(p.realtime.cpu_dma_latency_us, p.realtime.enforce);
  }
  m.dev.open();

  m.channel->startReceiving([&m](std::span<const uint8_t> d, const net::PeerAddress& from,
                                 int64_t t) { m.onDatagram(d, from, t); });
  m.sendPing();
  m.sendHeartbeat();
  auto fail = [&m] {
    if (m.render) m.render->stop();
    if (m.video) m.video->stopDecodeLoop();
    m.io.stop();
    m.video_io.stop();
    for (std::thread* t : {&m.decode_thread, &m.video_thread, &m.net_thread}) {
      if (t->joinable()) t->join();
    }
    m.drain.stop();
    m.dev.close();
  };
  try {
    if (!m.single) {
      // Multi mode: a thread per stage, each asleep while it has nothing to do.
      m.net_thread = detail::startIoThread(
          m.io, detail::rtConfig(p, "tele-m-net", th.receive_priority, m.cpus));
      if (m.video) {
        m.video_thread = detail::startIoThread(
            m.video_io, detail::rtConfig(p, "tele-m-video", th.video_priority, m.cpus));
        m.decode_thread =
            detail::startThread(detail::rtConfig(p, "tele-m-decode", th.decode_priority, m.cpus),
                                [&m] { m.video->decodeLoop(m.p.threading.time_slice_us); });
      }
      // The render stage runs with or without video: the VR arm is always displayed.
      m.render = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, "tele-m-render", th.render_priority, m.cpus),
          static_cast<int64_t>(std::llround(1e9 / p.video.render_hz)), [&m](const TickInfo&) {
            m.renderTick();
            return int64_t{0};
          });
      m.render->start();
    }
    m.haptic = std::make_unique<PeriodicThread>(
        detail::rtConfig(p, m.single ? "tele-m-single" : "tele-m-haptic", th.haptic_priority,
                         m.cpus),
        m.period_ns,
        [&m](const TickInfo& t) { return m.single ? m.singleTick(t) : m.hapticTick(t); });
    m.drain.add(m.rtlog);
    m.drain.start();
    m.haptic->start();
  } catch (...) {
    fail();
    throw;
  }
  m.t_start_ns = nowNs();
  m.cpu.start();
  m.started = true;
}

void MasterEngine::stop() {
  Impl& m = *impl_;
  if (!m.started) return;
  m.haptic->stop();
  if (m.render) m.render->stop();
  if (m.video) m.video->stopDecodeLoop();
  if (m.decode_thread.joinable()) m.decode_thread.join();
  m.io.stop();
  m.video_io.stop();
  if (m.net_thread.joinable()) m.net_thread.join();
  if (m.video_thread.joinable()) m.video_thread.join();
  m.channel->close();
  if (m.video) m.video->close();
  m.drain.stop();
  m.dev.writeForce(Vec3::Zero(), nowNs());
  m.dev.close();
  m.t_stop_ns = nowNs();
  m.cpu.stop();
  m.started = false;
}

uint32_t MasterEngine::sendCameraControl(net::CameraControlMsg control) {
  Impl& m = *impl_;
  if (!m.started) return 0;
  control.control_id = m.camera_control_id.fetch_add(1) + 1;
  std::array<uint8_t, net::kMaxDatagram> buf;
  // Its own sequence space: sendTo is thread-safe, the net thread's counters are not ours.
  const net::Header h{net::MsgType::kCameraControl, control.control_id, nowNs()};
  const size_t n = net::encode(h, control, buf);
  return m.channel->sendTo({buf.data(), n}, m.peer) ? control.control_id : 0;
}

uint32_t MasterEngine::requestEStop(bool engage) {
  Impl& m = *impl_;
  // The request stands from now: the haptic loop stops commanding at once, whatever the network.
  m.estop_requested.store(engage, std::memory_order_release);
  const uint32_t id = m.estop_request_id.fetch_add(1, std::memory_order_acq_rel) + 1;
  m.estop_requests.fetch_add(1, std::memory_order_relaxed);
  if (!m.started) return id;
  std::array<uint8_t, net::kMaxDatagram> buf;
  // Its own sequence space, as for camera controls; the heartbeat resends until applied.
  const net::Header h{net::MsgType::kEStop, id, nowNs()};
  const size_t n = net::encode(
      h, net::EStopMsg{engage ? net::EStopAction::kEngage : net::EStopAction::kClear, id}, buf);
  (void)m.channel->sendTo({buf.data(), n}, m.peer);
  return id;
}

void MasterEngine::enableDisplay() {
  Impl& m = *impl_;
  if (m.started || m.t_start_ns != 0) throw Error("enableDisplay() must come before start()");
  if (m.video && !m.feed.video()) {
    m.feed.enableVideo(m.p.video.width, m.p.video.height);
    m.video->setDisplay(m.feed.video());
  }
}

DisplayFeed& MasterEngine::display() {
  return impl_->feed;
}

const OperatorView& MasterEngine::operatorView() const {
  return impl_->vr;
}

uint16_t MasterEngine::videoPort() const {
  return impl_->video ? impl_->video->localPort() : 0;
}

uint16_t MasterEngine::controlPort() const {
  return impl_->channel ? impl_->channel->localPort() : 0;
}

MasterStatus MasterEngine::status() {
  Impl& m = *impl_;
  MasterStatus s;
  const HistogramSnapshot snap = m.ft_delay_ns.snapshot();
  const HistogramSnapshot win = snap.since(m.status_snap);
  m.status_snap = snap;
  s.ft_delay_ms_p50 = win.percentile(50) / 1e6;
  s.ft_delay_ms_p99 = win.percentile(99) / 1e6;
  s.ft_samples = win.count;
  Vec3 f;
  for (int i = 0; i < 3; ++i)
    f[i] = m.force_N[static_cast<size_t>(i)].load(std::memory_order_relaxed);
  s.force_N = f.norm();
  net::ClockEstimate ce;
  if (m.clock.read(ce) && ce.valid) {
    s.clock_synced = true;
    s.rtt_ms = nsToMs(ce.rtt_ns);
    s.clock_offset_ms = nsToMs(ce.offset_ns);
  }
  const int64_t now = nowNs();
  s.link_state = m.link.state(now);
  const int64_t sensed = m.newest_sensed_master_ns.load(std::memory_order_relaxed);
  s.ft_age_ms = sensed ? nsToMs(now - sensed) : 0.0;
  s.ft_lost = m.ft_lost.load(std::memory_order_relaxed);
  s.reanchors = m.reanchors.load(std::memory_order_relaxed);
  s.threading = m.p.threading.mode;
  if (m.video) {
    s.frames_decoded = m.video->framesDecoded();
    const HistogramSnapshot vs = m.video->latencyNs().snapshot();
    s.video_latency_ms_p50 = vs.since(m.status_video_snap).percentile(50) / 1e6;
    m.status_video_snap = vs;
  }
  if (m.camera_state.version() != 0) {
    net::CameraStateMsg cs;
    if (m.camera_state.read(cs)) {
      s.camera_valid = true;
      s.camera = cs;
    }
  }
  s.sync = m.vr.status();
  s.commands_refused = m.commands_refused.load(std::memory_order_relaxed);
  s.estop_requested = m.estop_requested.load();
  net::SafetyStateMsg ss;
  if (m.safety_state.version() != 0 && m.safety_state.read(ss)) {
    s.safety_valid = true;
    s.estop_engaged = ss.estop_engaged;
    s.slave_safety_stops = ss.stops;
    s.slave_last_stop = net::safetyStopName(ss.last_stop);
  }
  return s;
}

nlohmann::json MasterEngine::metrics() const {
  const Impl& m = *impl_;
  net::ClockEstimate ce;
  const bool synced = m.clock.read(ce) && ce.valid;
  const int64_t end = m.started ? nowNs() : m.t_stop_ns;
  Vec3 f;
  for (int i = 0; i < 3; ++i)
    f[i] = m.force_N[static_cast<size_t>(i)].load(std::memory_order_relaxed);
  nlohmann::json j = {
      {"side", "master"},
      {"version", {{"tele", versionString()}, {"git", gitRevision()}}},
      {"profile", m.p.profile.name},
      {"profile_source", m.p.profile.source},
      {"profile_resolved", profileJson(m.p)},
      {"duration_s", m.t_start_ns ? nsToS(end - m.t_start_ns) : 0.0},
      {"ft_delay_ms", histogramJson(m.ft_delay_ns.snapshot(), 1e6)},
      {"ft_samples_received", m.ft_accepted.load()},
      {"ft_samples_lost", m.ft_lost.load()},
      {"ft_samples_out_of_order", m.ft_out_of_order.load()},
      {"ft_samples_superseded", m.ft_superseded.load()},
      {"ft_delay_unrecorded", m.ft_delay_unrecorded.load()},
      {"ft_samples_unsynced", m.ft_unsynced.load()},
      {"ft_ring_overflow", m.ft_ring_overflow.load()},
      {"ft_stream_resets", m.ft_stream_resets.load()},
      {"ft_stale_fades", m.ft_stale_fades.load()},
      {"reanchors", m.reanchors.load()},
      {"link_state", m.link.state(end)},
      {"watchdog",
       {{"ft_stale_fades", m.ft_stale_fades.load()},
        {"fade_ms", histogramJson(m.fade_ns.snapshot(), 1e6)},
        {"reanchors", m.reanchors.load()},
        {"slave_resume_guards", m.slave_resume_guards.load()},
        {"ft_stale_ms", m.p.safety.ft_stale_ms},
        {"link_timeout_ms", m.p.safety.link_timeout_ms}}},
      {"commands_sent", m.commands_sent.load()},
      {"auth_rejected", m.security.authRejected()},
      {"replay_rejected", m.security.replayRejected()},
      {"security", m.security.metrics()},
      {"command_send_failures", m.channel ? m.channel->sendFailures() : 0},
      {"force",
       {{"last_N", {f[0], f[1], f[2]}},
        {"peak_N", m.peak_force_N.load()},
        {"clamped", m.fmap.clampCount()},
        {"rate_limited", m.fmap.rateLimitCount()}}},
      {"link",
       {{"state", m.link.state(end)},
        {"rtt_ms", synced ? nsToMs(ce.rtt_ns) : 0.0},
        {"rtt_last_ms", synced ? nsToMs(ce.rtt_last_ns) : 0.0},
        {"clock_offset_ms", synced ? nsToMs(ce.offset_ns) : 0.0},
        {"clock_samples", synced ? ce.samples : 0},
        {"clock_synced", synced},
        {"pongs_refused", m.pongs_refused.load()},
        {"pings_in_flight", m.pings.inFlight()}}},
      {"rejected", detail::rejectsJson(m.rejects, m.wrong_direction.load(),
                                       m.unexpected_peer.load(), m.ft_out_of_order.load())},
      {"phase_align",
       {{"enabled", m.aligner.enabled()},
        {"corrections", m.aligner.corrections()},
        {"total_shift_us", nsToUs(m.aligner.totalShiftNs())},
        {"wait_p50_us", nsToUs(m.aligner.lastWaitP50Ns())},
        {"delay_spread_us", nsToUs(m.aligner.spreadNs())},
        {"restarts", m.aligner.restarts()}}},
      {"rt_log_dropped", m.rtlog.dropped()},
      {"threading",
       {{"mode", m.p.threading.mode},
        {"time_slice_us", m.p.threading.time_slice_us},
        {"cpus", detail::cpuListText(m.cpus)}}},
      {"master_cpu_percent", m.cpu.percent()},
  };
  if (m.video) {
    const nlohmann::json v = m.video->metrics();
    j["video"] = v;
    j["video_latency_ms"] = histogramJson(m.video->latencyNs().snapshot(), 1e6);
    j["decode_ms"] = v["decode_ms"];
    for (const char* k : {"frames_decoded", "frames_dropped", "frames_composed", "jpeg_bytes_mean",
                          "compression_rate"}) {
      j[k] = v[k];
    }
  }
  net::CameraStateMsg cs;
  if (m.camera_state.version() != 0 && m.camera_state.read(cs)) {
    j["camera"] = {{"pan_rad", cs.pan_rad},
                   {"tilt_rad", cs.tilt_rad},
                   {"hfov_rad", cs.hfov_rad},
                   {"follow_hand", cs.follow_hand},
                   {"last_control_id", cs.last_control_id},
                   {"frames_sent", cs.frames_sent}};
  }
  net::SafetyStateMsg ss;
  const bool have_ss = m.safety_state.version() != 0 && m.safety_state.read(ss);
  j["safety"] = {
      {"force_clamped", m.fmap.clampCount()},
      {"force_rate_limited", m.fmap.rateLimitCount()},
      {"force_step_max_N", m.force_step_max_N.load()},
      {"max_force_N", m.p.master.max_force_N},
      {"max_force_rate_N_per_s", m.p.master.max_force_rate_N_per_s},
      {"estop_requested", m.estop_requested.load()},
      {"estop_requests", m.estop_requests.load()},
      {"estop_resends", m.estop_resends.load()},
      {"estop_engaged", have_ss && ss.estop_engaged},
      {"slave_reported", have_ss},
      {"slave_stops", have_ss ? ss.stops : 0},
      {"slave_refused", have_ss ? ss.refused : 0},
      {"slave_last_stop", net::safetyStopName(have_ss ? ss.last_stop : net::SafetyStop::kNone)}};
  j["sync"] = m.vr.metrics(m.commands_refused.load(), m.gate_timeouts.load());
  j["sync"]["commands_gated"] = m.commands_gated.load();
  if (m.render) {
    j["render_wake_latency_us"] = histogramJson(m.render->wakeLatencyNs().snapshot(), 1e3);
  }
  if (m.haptic) {
    j["haptic_wake_latency_us"] = histogramJson(m.haptic->wakeLatencyNs().snapshot(), 1e3);
    j["haptic_ticks"] = m.haptic->ticks();
    j["haptic_missed_deadlines"] = m.haptic->missedDeadlines();
    j["realtime"] = detail::realtimeJson(*m.haptic, m.memory_locked,
                                         m.cpu_latency != nullptr && m.cpu_latency->active());
  }
  return j;
}

}  // namespace tele
