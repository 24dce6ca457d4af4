#include "tele/engine/slave_engine.hpp"

#include <asio/steady_timer.hpp>
#include <cmath>
#include <future>
#include <thread>

#include "side_common.hpp"
#include "slave_camera.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/drivers/motion_planner.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele {

namespace {

using detail::bump;

struct CommandArrival {
  net::CommandMsg cmd;
  uint32_t seq = 0;
  int64_t sent_ns = 0;      // master clock (the command's header)
  int64_t received_ns = 0;  // slave clock
};

// The motion in progress, as the control thread reports it (MotionReportMsg).
struct MotionTrack {
  bool moving = false;
  uint32_t motion_id = 0;
  uint32_t replans = 0;
  int64_t start_ns = 0;
  int64_t segment_ns = 0;
  Pose X_start;
  Vec3 p_segment = Vec3::Zero();
  Pose target;
  double L_mm = 0.0;
  CommandArrival cmd;  // the command of the latest (re)plan
};

// The arm came to rest this close to its target: arrived; farther: stopped short.
constexpr double kArrivedTolerance_m = 1e-3;

}  // namespace

struct SlaveEngine::Impl {
  Impl(const Profile& profile, RobotArm& a, ForceTorqueSensor& f, Camera* cam)
      : p(profile),
        arm(a),
        fts(f),
        single(profile.slave.threading.mode == "single"),
        clock{msToNs(profile.slave.clock_offset_ms)},
        period_ns(static_cast<int64_t>(std::llround(1e9 / profile.slave.control_rate_hz))),
        fts_divider(
            static_cast<uint64_t>(std::llround(profile.slave.control_rate_hz / f.rateHz()))),
        arm_state_divider(std::max<uint64_t>(
            1, static_cast<uint64_t>(
                   std::llround(profile.slave.control_rate_hz / profile.sync.arm_state_hz)))),
        link(profile.net.link_timeout_ms) {
    if (f.rateHz() <= 0.0 || f.rateHz() > profile.slave.control_rate_hz) {
      throw ConfigError("force-torque sensor rate " + std::to_string(f.rateHz()) +
                        " Hz must be positive and at most slave.control_rate_hz");
    }
    if (cam && p.video.enabled) camera = std::make_unique<detail::SlaveCamera>(p, *cam, clock);
  }

  // Single-thread mode: receive, control and camera in one tick, in that order. Only the control
  // step is a real-time section: Asio's poll and the JPEG encoder lock and allocate.
  int64_t singleTick(const TickInfo& t) noexcept {
    setRealtimeSection(false);
    io.poll();
    setRealtimeSection(true);
    const int64_t shift = controlTick(t);
    setRealtimeSection(false);
    if (camera && t.wake_ns >= next_frame_ns) {
      // On schedule; after a stall, a period from now rather than a burst of catch-up frames.
      next_frame_ns += frame_period_ns;
      if (next_frame_ns <= t.wake_ns) next_frame_ns = t.wake_ns + frame_period_ns;
      camera->captureTick();
    }
    setRealtimeSection(true);
    return shift;
  }

  // ---- control thread (real-time) ------------------------------------------------------------

  // One control tick: the arm stepped to now (a motion that ends is reported), the newest command
  // handed to it (a motion that starts is reported), the arm state and the FTS sampled and sent.
  // Real-time safe.
  int64_t controlTick(const TickInfo& t) noexcept {
    const int64_t now = clock.now();
    arm.update(now);
    if (track.moving && !arm.state().moving) {
      const bool arrived =
          (arm.state().X_base_hand.p - track.target.p).norm() <= kArrivedTolerance_m;
      sendMotionReport(arrived ? net::MotionEvent::kCompleted : net::MotionEvent::kStopped, now);
      track.moving = false;
    }

    // Only the newest command matters; older ones in the ring are superseded.
    CommandArrival c;
    bool got = false;
    while (cmd_ring.tryPop(c)) {
      if (got) bump(commands_superseded);
      got = true;
      newest_cmd = c;
    }
    if (got) applyCommand(newest_cmd, now);
    const ArmState& st = arm.state();
    hand.write(st.X_base_hand);
    moving.store(st.moving, std::memory_order_relaxed);

    if (t.index % arm_state_divider == 0) sendArmState(st, now);
    if (t.index % fts_divider == 0) sampleAndSend(st);
    return 0;
  }

  // Real-time safe.
  void applyCommand(const CommandArrival& c, int64_t now) noexcept {
    const Pose before = arm.state().X_base_hand;
    if (arm.state().moving) bump(commands_while_moving);
    const CommandResult result = arm.commandHandPose(c.cmd.X_base_hand, now);
    last_applied_seq.store(c.seq, std::memory_order_relaxed);
    const bool wants_report = (c.cmd.flags & net::kCommandReportResult) != 0;
    switch (result) {
      case CommandResult::kAccepted: bump(commands_applied); break;
      case CommandResult::kUnchanged:
        bump(commands_unchanged);
        if (wants_report) sendOutcome(net::MotionEvent::kUnchanged, c, now);
        return;
      case CommandResult::kUnreachable:
      case CommandResult::kInvalid:
        bump(result == CommandResult::kUnreachable ? commands_unreachable : commands_invalid);
        // Reported when asked, and once per refused target while streaming, so that the master's
        // display learns the arm did not go there.
        if (wants_report || !have_refused ||
            !MotionPlanner::sameTarget(c.cmd.X_base_hand, last_refused)) {
          sendOutcome(net::MotionEvent::kRefused, c, now);
        }
        have_refused = true;
        last_refused = c.cmd.X_base_hand;
        return;
    }
    const ArmState& st = arm.state();
    const bool starts = !track.moving || st.motion_id != track.motion_id;
    if (starts) {
      track.moving = true;
      track.motion_id = static_cast<uint32_t>(st.motion_id);
      track.replans = 0;
      track.start_ns = now;
      track.X_start = before;
    }
    ++track.replans;
    track.segment_ns = now;
    track.p_segment = before.p;
    track.target = c.cmd.X_base_hand;
    track.L_mm = (c.cmd.X_base_hand.p - before.p).norm() * 1e3;
    track.cmd = c;
    if (starts) sendMotionReport(net::MotionEvent::kStarted, now);
  }

  // Real-time safe.
  void sendMotionReport(net::MotionEvent event, int64_t now) noexcept {
    net::MotionReportMsg r;
    r.event = event;
    r.motion_id = track.motion_id;
    r.command_seq = track.cmd.seq;
    r.replans = track.replans;
    r.command_sent_ns = track.cmd.sent_ns;
    r.command_received_ns = track.cmd.received_ns;
    r.motion_start_ns = track.start_ns;
    r.segment_start_ns = track.segment_ns;
    r.event_ns = now;
    r.X_start = track.X_start;
    r.X_final = arm.state().X_base_hand;
    r.p_segment_start = track.p_segment;
    r.L_mm = track.L_mm;
    sendToMaster(r, motion_reports_sent);
  }

  // The outcome of a reporting command that started no motion. Real-time safe.
  void sendOutcome(net::MotionEvent event, const CommandArrival& c, int64_t now) noexcept {
    net::MotionReportMsg r;
    r.event = event;
    r.motion_id = track.motion_id;
    r.command_seq = c.seq;
    r.command_sent_ns = c.sent_ns;
    r.command_received_ns = c.received_ns;
    r.motion_start_ns = r.segment_start_ns = r.event_ns = now;
    r.X_start = r.X_final = arm.state().X_base_hand;
    r.p_segment_start = r.X_final.p;
    sendToMaster(r, motion_reports_sent);
  }

  // Real-time safe.
  void sendArmState(const ArmState& st, int64_t now) noexcept {
    net::ArmStateMsg m;
    m.sampled_ns = now;
    m.X_base_hand = st.X_base_hand;
    m.q = st.q;
    m.motion_id = static_cast<uint32_t>(st.motion_id);
    m.moving = st.moving;
    sendToMaster(m, arm_states_sent);
  }

  // From the control thread (its own sequence numbers), to whoever the master is. Real-time safe.
  void sendToMaster(const net::Payload& payload, std::atomic<uint64_t>& sent) noexcept {
    net::PeerAddress to;
    if (!peer.read(to)) return;
    std::array<uint8_t, net::kMaxDatagram> buf;
    const size_t n =
        net::encode(net::Header{net::typeOf(payload), ++control_seq, clock.now()}, payload, buf);
    if (n != 0 && channel->sendTo({buf.data(), n}, to)) bump(sent);
  }

  void sampleAndSend(const ArmState& st) noexcept {
    const FtReading r = fts.sample(clock.now());
    // Tare: average the first readings (arm at rest, free of contact) and remove that bias.
    if (tare_count < p.fts.tare_samples) {
      tare_sum.force_N += r.w_sensor.force_N;
      tare_sum.torque_Nm += r.w_sensor.torque_Nm;
      if (++tare_count == p.fts.tare_samples) {
        bias.force_N = tare_sum.force_N / tare_count;
        bias.torque_Nm = tare_sum.torque_Nm / tare_count;
      }
      return;
    }
    net::FtSampleMsg s;
    s.sample_index = ft_index++;
    s.sensed_ns = r.sensed_ns;
    s.w_sensor.force_N = r.w_sensor.force_N - bias.force_N;
    s.w_sensor.torque_Nm = r.w_sensor.torque_Nm - bias.torque_Nm;
    s.R_base_sensor = st.X_base_sensor.q;
    s.contact = r.contact;
    for (int i = 0; i < 3; ++i) {
      last_force_N[static_cast<size_t>(i)].store(s.w_sensor.force_N[i], std::memory_order_relaxed);
    }

    // Sent the moment it is sensed, to whoever the master is.
    net::PeerAddress to;
    if (!peer.read(to)) {
      bump(ft_unsent_no_peer);
      return;
    }
    std::array<uint8_t, net::kMaxDatagram> buf;
    const size_t n =
        net::encode(net::Header{net::MsgType::kFtSample, ++ft_seq, clock.now()}, s, buf);
    if (channel->sendTo({buf.data(), n}, to)) bump(ft_samples_sent);
  }

  // ---- network-receive thread ----------------------------------------------------------------

  void onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from, int64_t t_mono_ns) {
    const int64_t t = t_mono_ns + clock.offset_ns;
    net::Message m;
    const net::DecodeError e = net::decode(d, m);
    if (e != net::DecodeError::kOk) {
      rejects.count(e);
      return;
    }
    // Only what a master sends is for us; the rest is counted and dropped before it can teach
    // us a peer.
    const auto* c = std::get_if<net::CommandMsg>(&m.payload);
    const auto* ping = std::get_if<net::ClockPingMsg>(&m.payload);
    const auto* hb = std::get_if<net::HeartbeatMsg>(&m.payload);
    const auto* cc = std::get_if<net::CameraControlMsg>(&m.payload);
    if (!c && !ping && !cc && !(hb && hb->role == net::Role::kMaster)) {
      bump(wrong_direction);
      return;
    }
    if (!acceptSender(from, t)) {
      bump(unexpected_peer);
      return;
    }
    if (c) {
      // Commands are applied in the order the master sent them.
      if (have_cmd && m.header.sender_ns <= last_cmd_sender_ns) {
        bump(commands_out_of_order);
        return;
      }
      have_cmd = true;
      last_cmd_sender_ns = m.header.sender_ns;
      bump(commands_received);
      if (!cmd_ring.tryPush(CommandArrival{*c, m.header.seq, m.header.sender_ns, t})) {
        bump(cmd_ring_overflow);
      }
    } else if (ping) {
      const net::ClockPongMsg pong{ping->ping_id, ping->t1_ns, t, clock.now()};
      sendFromNet(pong, pong.t3_ns);
    } else if (cc) {
      if (camera) {
        camera->pushControl(*cc);
      } else {
        bump(camera_controls_without_camera);
      }
    }
  }

  // The master is the first sender; another takes over only after the current one has been
  // silent for the link timeout (it restarted), so stray senders cannot steer the arm or divert
  // the FT stream. A take-over starts a new session: command ordering restarts with it.
  bool acceptSender(const net::PeerAddress& from, int64_t t) {
    if (!(from == master)) {
      if (master.valid() && t - link.lastNs() <= msToNs(p.net.link_timeout_ms)) return false;
      master = from;
      peer.write(from);
      have_cmd = false;
      bump(master_changes);
    }
    link.heard(t);
    return true;
  }

  void sendHeartbeat() {
    Pose h;
    if (master.valid() && hand.read(h)) {
      sendFromNet(net::HeartbeatMsg{net::Role::kSlave, last_applied_seq.load(), h}, clock.now());
      // The camera's state rides along, so the master sees what its controls did.
      if (camera) sendFromNet(camera->state(), clock.now());
    }
    heartbeat_timer.expires_after(std::chrono::nanoseconds(msToNs(p.net.heartbeat_ms)));
    heartbeat_timer.async_wait([this](asio::error_code ec) {
      if (!ec) sendHeartbeat();
    });
  }

  void sendFromNet(const net::Payload& payload, int64_t t_ns) {
    std::array<uint8_t, net::kMaxDatagram> buf;
    const size_t n = net::encode(net::Header{net::typeOf(payload), ++net_seq, t_ns}, payload, buf);
    channel->sendTo({buf.data(), n}, master);
  }

  // ---- state ---------------------------------------------------------------------------------

  Profile p;
  RobotArm& arm;
  ForceTorqueSensor& fts;
  bool single;
  detail::SideClock clock;
  int64_t period_ns;
  uint64_t fts_divider;
  uint64_t arm_state_divider;
  asio::io_context io;
  std::unique_ptr<net::UdpChannel> channel;
  asio::steady_timer heartbeat_timer{io};
  std::thread net_thread;
  std::unique_ptr<PeriodicThread> control;
  std::unique_ptr<detail::SlaveCamera> camera;
  std::unique_ptr<PeriodicThread> camera_thread;
  int64_t frame_period_ns = 0;
  int64_t next_frame_ns = 0;
  std::vector<int> cpus;
  detail::ProcessCpu cpu;
  bool memory_locked = false;
  std::unique_ptr<CpuLatencyRequest> cpu_latency;
  bool started = false;
  int64_t t_start_ns = 0;
  int64_t t_stop_ns = 0;

  // Hand-offs.
  SpscRing<CommandArrival> cmd_ring{256};
  Mailbox<net::PeerAddress> peer;
  Mailbox<Pose> hand;
  std::atomic<uint32_t> last_applied_seq{0};
  std::atomic<bool> moving{false};

  // Control-thread state.
  CommandArrival newest_cmd;
  MotionTrack track;
  bool have_refused = false;
  Pose last_refused;         // the newest refused target
  uint32_t control_seq = 0;  // sequence of the control thread's reports and arm states
  std::atomic<uint64_t> motion_reports_sent{0};
  std::atomic<uint64_t> commands_while_moving{0};  // blocking mode keeps this at zero
  std::atomic<uint64_t> arm_states_sent{0};
  int tare_count = 0;
  Wrench tare_sum;
  Wrench bias;
  uint64_t ft_index = 0;
  uint32_t ft_seq = 0;
  std::atomic<uint64_t> commands_applied{0};
  std::atomic<uint64_t> commands_unchanged{0};
  std::atomic<uint64_t> commands_unreachable{0};
  std::atomic<uint64_t> commands_invalid{0};
  std::atomic<uint64_t> commands_superseded{0};
  std::atomic<uint64_t> ft_samples_sent{0};
  std::atomic<uint64_t> ft_unsent_no_peer{0};
  std::array<std::atomic<double>, 3> last_force_N{};

  // Receive-thread state.
  net::RejectCounters rejects;
  detail::LinkWatch link;
  net::PeerAddress master;
  uint32_t net_seq = 0;
  bool have_cmd = false;
  int64_t last_cmd_sender_ns = 0;
  std::atomic<uint64_t> commands_received{0};
  std::atomic<uint64_t> commands_out_of_order{0};
  std::atomic<uint64_t> cmd_ring_overflow{0};
  std::atomic<uint64_t> wrong_direction{0};
  std::atomic<uint64_t> unexpected_peer{0};
  std::atomic<uint64_t> master_changes{0};
  std::atomic<uint64_t> camera_controls_without_camera{0};
};

SlaveEngine::SlaveEngine(const Profile& profile, RobotArm& arm, ForceTorqueSensor& fts,
                         Camera* camera)
    : impl_(std::make_unique<Impl>(profile, arm, fts, camera)) {}

SlaveEngine::~SlaveEngine() {
  stop();
}

void SlaveEngine::start() {
  Impl& s = *impl_;
  if (s.started) return;
  if (s.t_start_ns != 0) throw Error("SlaveEngine runs once: construct a new one to start again");
  const Profile& p = s.p;
  const SlaveThreadingConfig& th = p.slave.threading;
  s.cpus = effectiveCpus(p, "slave");
  s.channel = std::make_unique<net::UdpChannel>(s.io, p.net.slave_host, p.net.slave_control_port,
                                                "slave control");
  if (p.realtime.lock_memory) s.memory_locked = lockProcessMemory(p.realtime.enforce);
  if (p.realtime.cpu_dma_latency_us >= 0) {
    s.cpu_latency =
        std::make_unique<CpuLatencyRequest>(p.realtime.cpu_dma_latency_us, p.realtime.enforce);
  }
  s.arm.open();
  try {
    s.fts.open();
  } catch (...) {
    s.arm.close();
    throw;
  }
  try {
    if (s.camera) s.camera->open(s.io, s.master);
  } catch (...) {
    s.fts.close();
    s.arm.close();
    throw;
  }
  s.hand.write(s.arm.state().X_base_hand);

  s.channel->startReceiving([&s](std::span<const uint8_t> d, const net::PeerAddress& from,
                                 int64_t t) { s.onDatagram(d, from, t); });
  s.sendHeartbeat();
  auto fail = [&s] {
    s.io.stop();
    if (s.net_thread.joinable()) s.net_thread.join();
    if (s.camera) s.camera->close();
    s.fts.close();
    s.arm.close();
  };
  try {
    if (!s.single) {
      s.net_thread = detail::startIoThread(
          s.io, detail::rtConfig(p, "tele-s-net", th.receive_priority, s.cpus));
    }
    s.frame_period_ns = static_cast<int64_t>(std::llround(1e9 / p.video.fps));
    s.next_frame_ns = nowNs();
    s.control = std::make_unique<PeriodicThread>(
        detail::rtConfig(p, s.single ? "tele-s-single" : "tele-s-control", th.control_priority,
                         s.cpus),
        s.period_ns,
        [&s](const TickInfo& t) { return s.single ? s.singleTick(t) : s.controlTick(t); });
    s.control->start();
    if (s.camera && !s.single) {
      // Rendering and encoding may allocate (libjpeg-turbo): not a real-time section.
      s.camera_thread = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, "tele-s-camera", th.camera_priority, s.cpus), s.frame_period_ns,
          [&s](const TickInfo&) {
            s.camera->captureTick();
            return int64_t{0};
          },
          false);
      s.camera_thread->start();
    }
  } catch (...) {
    if (s.control) s.control->stop();
    fail();
    throw;
  }
  s.t_start_ns = nowNs();
  s.cpu.start();
  s.started = true;
}

void SlaveEngine::stop() {
  Impl& s = *impl_;
  if (!s.started) return;
  if (s.camera_thread) s.camera_thread->stop();
  s.control->stop();
  s.arm.hold(s.clock.now());
  s.io.stop();
  if (s.net_thread.joinable()) s.net_thread.join();
  s.channel->close();
  if (s.camera) s.camera->close();
  s.fts.close();
  s.arm.close();
  s.t_stop_ns = nowNs();
  s.cpu.stop();
  s.started = false;
}

uint16_t SlaveEngine::controlPort() const {
  return impl_->channel ? impl_->channel->localPort() : 0;
}

uint16_t SlaveEngine::videoPort() const {
  return impl_->camera ? impl_->camera->localPort() : 0;
}

SlaveStatus SlaveEngine::status() const {
  const Impl& s = *impl_;
  SlaveStatus st;
  st.link_state = s.link.state(s.clock.now());
  st.commands_received = s.commands_received.load();
  st.ft_samples_sent = s.ft_samples_sent.load();
  Vec3 f;
  for (int i = 0; i < 3; ++i) f[i] = s.last_force_N[static_cast<size_t>(i)].load();
  st.force_N = f.norm();
  st.moving = s.moving.load();
  st.rejected = s.rejects.total() + s.wrong_direction.load() + s.unexpected_peer.load() +
                s.commands_out_of_order.load();
  return st;
}

namespace {
std::string masterAddress(const SlaveEngine::Impl& s) {
  net::PeerAddress a;
  return s.peer.read(a) ? a.toString() : "(none)";
}
}  // namespace

nlohmann::json SlaveEngine::metrics() const {
  const Impl& s = *impl_;
  const int64_t end = s.started ? nowNs() : s.t_stop_ns;
  nlohmann::json j = {
      {"side", "slave"},
      {"profile", s.p.profile.name},
      {"profile_source", s.p.profile.source},
      {"duration_s", s.t_start_ns ? nsToS(end - s.t_start_ns) : 0.0},
      {"commands_received", s.commands_received.load()},
      {"commands_applied", s.commands_applied.load()},
      {"commands_unchanged", s.commands_unchanged.load()},
      {"commands_superseded", s.commands_superseded.load()},
      {"commands_refused",
       {{"unreachable", s.commands_unreachable.load()}, {"invalid", s.commands_invalid.load()}}},
      {"command_ring_overflow", s.cmd_ring_overflow.load()},
      {"ft_samples_sent", s.ft_samples_sent.load()},
      {"ft_unsent_no_peer", s.ft_unsent_no_peer.load()},
      {"ft_send_failures", s.channel ? s.channel->sendFailures() : 0},
      {"tare",
       {{"samples", s.tare_count},
        {"bias_N", {s.bias.force_N[0], s.bias.force_N[1], s.bias.force_N[2]}}}},
      {"arm", {{"motions", s.arm.state().motion_id}, {"moving", s.moving.load()}}},
      {"motion_reports_sent", s.motion_reports_sent.load()},
      {"commands_while_moving", s.commands_while_moving.load()},
      {"arm_states_sent", s.arm_states_sent.load()},
      {"link",
       {{"state", s.link.state(s.clock.now())},
        {"master", masterAddress(s)},
        {"master_changes", s.master_changes.load()}}},
      {"rejected", detail::rejectsJson(s.rejects, s.wrong_direction.load(),
                                       s.unexpected_peer.load(), s.commands_out_of_order.load())},
      {"threading",
       {{"mode", s.p.slave.threading.mode},
        {"time_slice_us", s.p.slave.threading.time_slice_us},
        {"cpus", detail::cpuListText(s.cpus)}}},
      {"camera_controls_without_camera", s.camera_controls_without_camera.load()},
      {"cpu_percent", s.cpu.percent()},
  };
  if (s.camera) {
    j["video"] = s.camera->metrics();
    j["jpeg_bytes_mean"] = j["video"]["jpeg_bytes_mean"];
    j["frames_sent"] = j["video"]["frames_sent"];
  }
  if (s.camera_thread) {
    j["camera_wake_latency_us"] = histogramJson(s.camera_thread->wakeLatencyNs().snapshot(), 1e3);
  }
  if (s.control) {
    j["control_wake_latency_us"] = histogramJson(s.control->wakeLatencyNs().snapshot(), 1e3);
    j["control_ticks"] = s.control->ticks();
    j["control_missed_deadlines"] = s.control->missedDeadlines();
    j["realtime"] = detail::realtimeJson(*s.control, s.memory_locked,
                                         s.cpu_latency != nullptr && s.cpu_latency->active());
  }
  return j;
}

}  // namespace tele
