#include "tele/engine/slave_engine.hpp"

#include <asio/steady_timer.hpp>
#include <cmath>
#include <future>
#include <thread>

#include "link_security.hpp"
#include "side_common.hpp"
#include "slave_camera.hpp"
#include "tele/core/error.hpp"
#include "tele/core/histogram.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/version.hpp"
#include "tele/drivers/motion_planner.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/rt_log.hpp"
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
// After a watchdog stop, the first command obeyed must be this close to the held hand.
constexpr double kResumeTolerance_m = 5e-3;
// A measured hand this far outside the workspace box is held (commands outside are refused
// exactly at the box).
constexpr double kWorkspaceTolerance_m = 1e-3;
// While contact-stopped, a command moving the hand into the contact by more than this (along
// the contact force) is refused.
constexpr double kContactTolerance_m = 0.05e-3;
// A contact stop ends once the force has eased below this share of safety.contact_stop_N.
constexpr double kContactRelease = 0.8;

Vec3 toVec3(const std::array<double, 3>& a) {
  return Vec3(a[0], a[1], a[2]);
}

bool insideBox(const Vec3& p, const Vec3& lo, const Vec3& hi, double tolerance_m) {
  return (p.array() >= lo.array() - tolerance_m).all() &&
         (p.array() <= hi.array() + tolerance_m).all();
}

// Stores v into a peak that only the calling thread writes. Real-time safe.
void raisePeak(std::atomic<double>& peak, double v) noexcept {
  if (v > peak.load(std::memory_order_relaxed)) peak.store(v, std::memory_order_relaxed);
}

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
        link(profile.safety.link_timeout_ms),
        security(profile, net::Role::kSlave) {
    if (f.rateHz() <= 0.0 || f.rateHz() > profile.slave.control_rate_hz) {
      throw ConfigError("force-torque sensor rate " + std::to_string(f.rateHz()) +
                        " Hz must be positive and at most slave.control_rate_hz");
    }
    if (cam && p.video.enabled) camera = std::make_unique<detail::SlaveCamera>(p, *cam, clock);
    // The arm plans no motion faster than the limits; controlTick checks what it measures.
    arm.setSpeedLimits(p.safety.max_hand_speed_m_per_s, p.safety.max_joint_speed_rad_per_s);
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
    // The safety checks come first: a stop is reported below as the motion's end.
    watchdogCheck(now);
    estopCheck(now);
    measuredCheck(now);
    if (track.moving && !arm.state().moving) {
      const bool arrived =
          (arm.state().X_base_hand.p - track.target.p).norm() <= kArrivedTolerance_m;
      sendMotionReport(arrived ? net::MotionEvent::kCompleted : net::MotionEvent::kStopped, now);
      track.moving = false;
    }

    // Only the newest command matters; older ones in the ring are superseded. Engaged, the
    // e-stop refuses them all; held by the watchdog, or older than the link timeout (queued
    // behind a stall), they are stale and dropped.
    CommandArrival c;
    bool got = false;
    while (cmd_ring.tryPop(c)) {
      if (estop_held) {
        bump(estop_refused);
        bump(safety_refused);
        if ((c.cmd.flags & net::kCommandReportResult) != 0) {
          sendOutcome(net::MotionEvent::kRefused, c, now);
        }
        continue;
      }
      if (watchdog_stopped || now - c.received_ns > link_timeout_ns) {
        bump(commands_stale);
        continue;
      }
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

  // ---- safety (docs/safety.md) ----------------------------------------------------------------

  // Holds the arm for `why`, counted and reported to the master. Real-time safe.
  void safetyStop(net::SafetyStop why, int64_t now) noexcept {
    arm.hold(now);
    last_stop.store(static_cast<uint8_t>(why), std::memory_order_relaxed);
    bump(safety_stops);
    sendSafetyState();
  }

  // The watchdog: nothing valid from the master (command, heartbeat, anything) for
  // safety.link_timeout_ms holds the arm; the first valid datagram after lets commands through
  // again. Real-time safe.
  void watchdogCheck(int64_t now) noexcept {
    const int64_t last = link.lastNs();
    const bool down = last != 0 && now - last > link_timeout_ns;
    if (down && !watchdog_stopped) {
      watchdog_stopped = true;
      watchdog_delay_ns.record(now - last);
      bump(watchdog_stops);
      safetyStop(net::SafetyStop::kWatchdog, now);
      held_p = arm.state().X_base_hand.p;
      resume_guard.store(true, std::memory_order_relaxed);
      rtlog.warn("watchdog: nothing valid from the master for {:.1f} ms: arm held",
                 nsToMs(now - last));
    } else if (!down && watchdog_stopped) {
      watchdog_stopped = false;
      resume_pending = true;
      bump(watchdog_resumes);
      rtlog.info("watchdog: the master is back: commands resume");
    }
  }

  // The e-stop the receive thread latched: held at once (also when engaged and cleared between
  // two ticks), every command refused until it is cleared. Real-time safe.
  void estopCheck(int64_t now) noexcept {
    const uint64_t engages = estop_engage_seq.load(std::memory_order_acquire);
    const bool engaged = estop_engaged.load(std::memory_order_acquire);
    if (engages != estop_engages_seen) {
      estop_engages_seen = engages;
      safetyStop(net::SafetyStop::kEStop, now);
      rtlog.warn("e-stop engaged: arm held, commands refused until cleared");
    }
    if (estop_held && !engaged) rtlog.info("e-stop cleared: commands obeyed again");
    estop_held = engaged;
  }

  // The arm's measured state against the limits: hand and joint speed by finite differences
  // over the tick, the hand inside the workspace box. Real-time safe.
  void measuredCheck(int64_t now) noexcept {
    const ArmState& st = arm.state();
    if (prev_ns != 0 && now > prev_ns) {
      const double dt_s = nsToS(now - prev_ns);
      const double hand_m_per_s = (st.X_base_hand.p - prev_p).norm() / dt_s;
      const double joint_rad_per_s = (st.q - prev_q).cwiseAbs().maxCoeff() / dt_s;
      raisePeak(peak_hand_speed, hand_m_per_s);
      raisePeak(peak_joint_speed, joint_rad_per_s);
      if (hand_m_per_s > p.safety.max_hand_speed_m_per_s) {
        bump(hand_speed_stops);
        safetyStop(net::SafetyStop::kHandSpeed, now);
        rtlog.warn("hand speed {:.4f} m/s over the limit {:.4f} m/s: arm held", hand_m_per_s,
                   p.safety.max_hand_speed_m_per_s);
      } else if (joint_rad_per_s > p.safety.max_joint_speed_rad_per_s) {
        bump(joint_speed_stops);
        safetyStop(net::SafetyStop::kJointSpeed, now);
        rtlog.warn("joint speed {:.4f} rad/s over the limit {:.4f} rad/s: arm held",
                   joint_rad_per_s, p.safety.max_joint_speed_rad_per_s);
      }
    }
    // Outside the box (a replan overshooting, a drifting arm): held once per excursion.
    const bool inside = insideBox(st.X_base_hand.p, ws_min, ws_max, kWorkspaceTolerance_m);
    if (!inside && !outside_held) {
      bump(workspace_stops);
      safetyStop(net::SafetyStop::kWorkspace, now);
      const Vec3& h = st.X_base_hand.p;
      rtlog.warn("hand at ({:.3f}, {:.3f}, {:.3f}) m outside the workspace: arm held", h.x(), h.y(),
                 h.z());
    }
    outside_held = !inside;
    prev_ns = now;
    prev_p = arm.state().X_base_hand.p;
    prev_q = arm.state().q;
  }

  // The tared contact force against safety.contact_stop_N: above it the arm is held, and while
  // it stays above the release level commands pressing further in are refused. Real-time safe.
  void contactCheck(const Vec3& f_base_N, int64_t now) noexcept {
    const double f = f_base_N.norm();
    raisePeak(peak_force_N, f);
    if (!contact_stopped && f > p.safety.contact_stop_N) {
      contact_stopped = true;
      bump(contact_stops);
      safetyStop(net::SafetyStop::kContact, now);
      rtlog.warn("contact force {:.1f} N over the limit {:.1f} N: arm held", f,
                 p.safety.contact_stop_N);
    } else if (contact_stopped && f < kContactRelease * p.safety.contact_stop_N) {
      contact_stopped = false;
      rtlog.info("contact force eased to {:.1f} N: commands obeyed again", f);
    }
    if (contact_stopped && f > 0.0) contact_dir = f_base_N / f;
  }

  // Why the slave refuses a command for safety before the arm sees it, or nullptr: the target
  // outside the workspace box, or pressing further into a contact that stopped the arm.
  // Real-time safe.
  std::atomic<uint64_t>* safetyRefusal(const Pose& target) noexcept {
    if (!insideBox(target.p, ws_min, ws_max, 0.0)) return &workspace_refused;
    if (contact_stopped &&
        (target.p - arm.state().X_base_hand.p).dot(contact_dir) < -kContactTolerance_m) {
      return &contact_refused;
    }
    return nullptr;
  }

  // The slave's safety state, from either thread (each with its own sequence). Real-time safe.
  [[nodiscard]] net::SafetyStateMsg safetyState() const noexcept {
    net::SafetyStateMsg m;
    m.estop_engaged = estop_engaged.load(std::memory_order_acquire);
    m.last_stop = static_cast<net::SafetyStop>(last_stop.load(std::memory_order_relaxed));
    m.last_estop_id = last_estop_id.load(std::memory_order_relaxed);
    m.stops = static_cast<uint32_t>(safety_stops.load(std::memory_order_relaxed));
    m.refused = static_cast<uint32_t>(safety_refused.load(std::memory_order_relaxed));
    m.resume_guard = resume_guard.load(std::memory_order_relaxed);
    return m;
  }

  // From the control thread. Real-time safe.
  void sendSafetyState() noexcept { sendToMaster(safetyState(), safety_states_sent); }

  // Real-time safe.
  void applyCommand(const CommandArrival& c, int64_t now) noexcept {
    const Pose before = arm.state().X_base_hand;
    const bool wants_report = (c.cmd.flags & net::kCommandReportResult) != 0;
    // After the watchdog let go, only a target near where the arm was held moves it: a master
    // that never saw the link go (master-to-slave loss only) may still be where its stylus
    // wandered, until it learns of the stop and re-anchors to the held pose.
    if (resume_pending && (c.cmd.X_base_hand.p - held_p).norm() > kResumeTolerance_m) {
      bump(watchdog_resume_refused);
      bump(safety_refused);
      refuseCommand(c, now, wants_report);
      return;
    }
    // The safety limits first: a refused target never reaches the arm. The first refusal of a
    // run of them is logged.
    if (std::atomic<uint64_t>* refused = safetyRefusal(c.cmd.X_base_hand)) {
      bump(*refused);
      bump(safety_refused);
      if (!refusing) {
        const Vec3& q = c.cmd.X_base_hand.p;
        rtlog.warn(refused == &workspace_refused
                       ? "command to ({:.3f}, {:.3f}, {:.3f}) m outside the workspace: refused"
                       : "command to ({:.3f}, {:.3f}, {:.3f}) m presses into the contact: refused",
                   q.x(), q.y(), q.z());
      }
      refusing = true;
      refuseCommand(c, now, wants_report);
      return;
    }
    refusing = false;
    if (arm.state().moving) bump(commands_while_moving);
    const CommandResult result = arm.commandHandPose(c.cmd.X_base_hand, now);
    last_applied_seq.store(c.seq, std::memory_order_relaxed);
    // The first command after the watchdog let go: how far it asks the arm from where it was
    // held (the master re-anchors, so this stays small: no jump).
    if (resume_pending) {
      resume_pending = false;
      resume_guard.store(false, std::memory_order_relaxed);
      resume_offset_um.record(std::llround((c.cmd.X_base_hand.p - held_p).norm() * 1e6));
    }
    switch (result) {
      case CommandResult::kAccepted: bump(commands_applied); break;
      case CommandResult::kUnchanged:
        bump(commands_unchanged);
        if (wants_report) sendOutcome(net::MotionEvent::kUnchanged, c, now);
        return;
      case CommandResult::kUnreachable:
      case CommandResult::kInvalid:
        bump(result == CommandResult::kUnreachable ? commands_unreachable : commands_invalid);
        refuseCommand(c, now, wants_report);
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

  // A refused target is reported when asked, and once per refused target while streaming, so
  // that the master's display learns the arm did not go there. Real-time safe.
  void refuseCommand(const CommandArrival& c, int64_t now, bool wants_report) noexcept {
    if (wants_report || !have_refused ||
        !MotionPlanner::sameTarget(c.cmd.X_base_hand, last_refused)) {
      sendOutcome(net::MotionEvent::kRefused, c, now);
    }
    have_refused = true;
    last_refused = c.cmd.X_base_hand;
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
    contactCheck(s.R_base_sensor * s.w_sensor.force_N, clock.now());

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
    const auto* es = std::get_if<net::EStopMsg>(&m.payload);
    if (!c && !ping && !cc && !es && !(hb && hb->role == net::Role::kMaster)) {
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
    } else if (es) {
      onEStop(*es, m.header.sender_ns);
    }
  }

  // Latches or clears the e-stop (the control thread holds the arm) and answers at once. A clear
  // older than this master's newest engage is stale (reordered or delayed) and ignored.
  void onEStop(const net::EStopMsg& es, int64_t sender_ns) {
    if (es.action == net::EStopAction::kEngage) {
      if (!estop_engaged.load(std::memory_order_relaxed)) {
        estop_engaged.store(true, std::memory_order_release);
        estop_engage_seq.store(estop_engage_seq.load(std::memory_order_relaxed) + 1,
                               std::memory_order_release);
        bump(estop_engagements);
      }
      if (!have_engage || sender_ns > last_engage_sender_ns) last_engage_sender_ns = sender_ns;
      have_engage = true;
    } else if (have_engage && sender_ns < last_engage_sender_ns) {
      bump(estop_stale_clears);
      return;
    } else if (estop_engaged.load(std::memory_order_relaxed)) {
      estop_engaged.store(false, std::memory_order_release);
      bump(estop_clears);
    }
    last_estop_id.store(es.request_id, std::memory_order_relaxed);
    sendFromNet(safetyState(), clock.now());
  }

  // The master is the first sender; another takes over only after the current one has been
  // silent for the link timeout (it restarted), so stray senders cannot steer the arm or divert
  // the FT stream. A take-over starts a new session: command ordering restarts with it.
  bool acceptSender(const net::PeerAddress& from, int64_t t) {
    if (!(from == master)) {
      if (master.valid() && t - link.lastNs() <= link_timeout_ns) return false;
      master = from;
      peer.write(from);
      have_cmd = false;
      have_engage = false;  // a new master may clear the e-stop it finds engaged
      bump(master_changes);
    }
    link.heard(t);
    return true;
  }

  void sendHeartbeat() {
    Pose h;
    if (master.valid() && hand.read(h)) {
      sendFromNet(net::HeartbeatMsg{net::Role::kSlave, last_applied_seq.load(), h}, clock.now());
      // The safety state too, so that a lost answer to an e-stop request is made good.
      sendFromNet(safetyState(), clock.now());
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

  // Safety limits (from [safety]) and the control thread's log.
  int64_t link_timeout_ns = msToNs(p.safety.link_timeout_ms);
  Vec3 ws_min = toVec3(p.safety.workspace_min_m);
  Vec3 ws_max = toVec3(p.safety.workspace_max_m);
  RtLog rtlog;
  RtLogDrain drain;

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
  std::atomic<uint64_t> commands_stale{0};

  // Control-thread safety state.
  bool watchdog_stopped = false;
  bool resume_pending = false;  // the watchdog let go; the next command's offset is recorded
  // From a watchdog stop until a command near the held hand is obeyed (kSafetyState).
  std::atomic<bool> resume_guard{false};
  Vec3 held_p = Vec3::Zero();  // where the watchdog held the hand
  bool estop_held = false;
  uint64_t estop_engages_seen = 0;
  bool contact_stopped = false;
  Vec3 contact_dir = Vec3::UnitZ();  // of the contact force (base frame) while stopped
  bool outside_held = false;
  bool refusing = false;  // the previous command was refused for safety
  int64_t prev_ns = 0;
  Vec3 prev_p = Vec3::Zero();
  JointVector prev_q = JointVector::Zero();
  Histogram watchdog_delay_ns;  // last valid datagram to the watchdog's stop
  Histogram resume_offset_um;   // first command after a resume from where the arm was held
  std::atomic<uint64_t> watchdog_stops{0};
  std::atomic<uint64_t> watchdog_resumes{0};
  std::atomic<uint64_t> watchdog_resume_refused{0};  // too far from the held pose after a resume
  std::atomic<uint64_t> workspace_refused{0};
  std::atomic<uint64_t> workspace_stops{0};
  std::atomic<uint64_t> hand_speed_stops{0};
  std::atomic<uint64_t> joint_speed_stops{0};
  std::atomic<uint64_t> contact_stops{0};
  std::atomic<uint64_t> contact_refused{0};
  std::atomic<uint64_t> estop_refused{0};
  std::atomic<uint64_t> safety_states_sent{0};
  std::atomic<uint64_t> safety_stops{0};    // every reason (wire: SafetyStateMsg::stops)
  std::atomic<uint64_t> safety_refused{0};  // every reason (wire: SafetyStateMsg::refused)
  std::atomic<uint8_t> last_stop{0};        // net::SafetyStop
  std::atomic<double> peak_hand_speed{0.0};
  std::atomic<double> peak_joint_speed{0.0};
  std::atomic<double> peak_force_N{0.0};

  // The e-stop latch: written by the receive thread, acted on by the control thread.
  std::atomic<bool> estop_engaged{false};
  std::atomic<uint64_t> estop_engage_seq{0};  // engagements, for the control thread to see each
  std::atomic<uint32_t> last_estop_id{0};
  std::atomic<uint64_t> estop_engagements{0};
  std::atomic<uint64_t> estop_clears{0};
  std::atomic<uint64_t> estop_stale_clears{0};
  bool have_engage = false;
  int64_t last_engage_sender_ns = 0;

  // Receive-thread state.
  net::RejectCounters rejects;
  detail::LinkWatch link;
  detail::LinkSecurity security;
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
  s.security.secure(*s.channel, detail::LinkSecurity::Channel::kControl);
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
    if (s.camera) {
      s.camera->open(s.io, s.master, s.security.session(detail::LinkSecurity::Channel::kVideo));
    }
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
    s.drain.add(s.rtlog);
    s.drain.start();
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
    s.drain.stop();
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
  s.drain.stop();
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
  st.auth_rejected = s.security.authRejected();
  st.replay_rejected = s.security.replayRejected();
  Pose hand;
  if (s.hand.read(hand)) st.X_base_hand = hand;
  st.watchdog_stops = s.watchdog_stops.load();
  st.watchdog_resumes = s.watchdog_resumes.load();
  st.estop_engaged = s.estop_engaged.load();
  st.safety_stops = s.safety_stops.load();
  st.last_stop = net::safetyStopName(static_cast<net::SafetyStop>(s.last_stop.load()));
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
      {"version", {{"tele", versionString()}, {"git", gitRevision()}}},
      {"profile", s.p.profile.name},
      {"profile_source", s.p.profile.source},
      {"profile_resolved", profileJson(s.p)},
      {"duration_s", s.t_start_ns ? nsToS(end - s.t_start_ns) : 0.0},
      {"commands_received", s.commands_received.load()},
      {"auth_rejected", s.security.authRejected()},
      {"replay_rejected", s.security.replayRejected()},
      {"security", s.security.metrics()},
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
      {"link_state", s.link.state(s.clock.now())},
      {"watchdog_stops", s.watchdog_stops.load()},
      {"watchdog",
       {{"stops", s.watchdog_stops.load()},
        {"resumes", s.watchdog_resumes.load()},
        {"resume_refused", s.watchdog_resume_refused.load()},
        {"stop_delay_ms", histogramJson(s.watchdog_delay_ns.snapshot(), 1e6)},
        {"commands_stale", s.commands_stale.load()},
        {"resume_offset_mm", histogramJson(s.resume_offset_um.snapshot(), 1e3)},
        {"link_timeout_ms", s.p.safety.link_timeout_ms}}},
      {"safety",
       {{"workspace_refused", s.workspace_refused.load()},
        {"workspace_stops", s.workspace_stops.load()},
        {"hand_speed_stops", s.hand_speed_stops.load()},
        {"joint_speed_stops", s.joint_speed_stops.load()},
        {"contact_stops", s.contact_stops.load()},
        {"contact_refused", s.contact_refused.load()},
        {"estop_engaged", s.estop_engaged.load()},
        {"estop_engagements", s.estop_engagements.load()},
        {"estop_clears", s.estop_clears.load()},
        {"estop_stale_clears", s.estop_stale_clears.load()},
        {"estop_refused", s.estop_refused.load()},
        {"stops", s.safety_stops.load()},
        {"refused", s.safety_refused.load()},
        {"last_stop", net::safetyStopName(static_cast<net::SafetyStop>(s.last_stop.load()))},
        {"peak_hand_speed_m_per_s", s.peak_hand_speed.load()},
        {"peak_joint_speed_rad_per_s", s.peak_joint_speed.load()},
        {"peak_force_N", s.peak_force_N.load()},
        {"safety_states_sent", s.safety_states_sent.load()},
        {"limits",
         {{"workspace_min_m", s.p.safety.workspace_min_m},
          {"workspace_max_m", s.p.safety.workspace_max_m},
          {"max_hand_speed_m_per_s", s.p.safety.max_hand_speed_m_per_s},
          {"max_joint_speed_rad_per_s", s.p.safety.max_joint_speed_rad_per_s},
          {"contact_stop_N", s.p.safety.contact_stop_N}}}}},
      {"rt_log_dropped", s.rtlog.dropped()},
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
