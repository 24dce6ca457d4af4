#include "slave_control.hpp"

#include <cmath>

#include "tele/arm/motion_planner.hpp"
#include "tele/core/counter.hpp"
#include "tele/core/error.hpp"

namespace tele::detail {

namespace {

// The arm came to rest this close to its target: arrived; farther: stopped short.
constexpr double kArrivedTolerance_m = 1e-3;

uint64_t divider(double rate_hz, double of_hz) {
  return std::max<uint64_t>(1, static_cast<uint64_t>(std::llround(rate_hz / of_hz)));
}

double checkedRate(const ForceTorqueSensor& fts, double control_hz) {
  if (fts.rateHz() <= 0.0 || fts.rateHz() > control_hz) {
    throw ConfigError("force-torque sensor rate " + std::to_string(fts.rateHz()) +
                      " Hz must be positive and at most slave.control_rate_hz");
  }
  return fts.rateHz();
}

}  // namespace

SlaveControl::SlaveControl(const Profile& p, RobotArm& arm, ForceTorqueSensor& fts,
                           const SideClock& clock, SafetySupervisor& safety, SlaveLink& link,
                           SpscRing<CommandArrival>& commands, Mailbox<Pose>& hand,
                           std::atomic<uint32_t>& applied_seq,
                           const Mailbox<net::EnergyMsg>& master_energy, RtLog& log)
    : p_(p),
      arm_(arm),
      fts_(fts),
      clock_(clock),
      safety_(safety),
      link_(link),
      commands_(commands),
      hand_(hand),
      applied_seq_(applied_seq),
      master_energy_(master_energy),
      fts_divider_(divider(p.slave.control_rate_hz, checkedRate(fts, p.slave.control_rate_hz))),
      arm_state_divider_(divider(p.slave.control_rate_hz, p.sync.arm_state_hz)),
      arm_faults_("arm update", "arm held", log),
      fts_faults_("force-torque sensor", "sample dropped, arm held", log) {
  // The arm plans no motion faster than the limits; tick() checks what it measures.
  arm_.setSpeedLimits(p.safety.max_hand_speed_m_per_s, p.safety.max_joint_speed_rad_per_s);
  tare_out_.write(tare_);
  if (p.control.architecture != ControlArchitecture::kDirect) {
    pc_ = std::make_unique<SlavePassivity>(SlavePassivity::Params{p.arm.servo_stiffness_N_per_m});
  }
  if (p.control.architecture == ControlArchitecture::kLocalModel) {
    estimator_ = std::make_unique<SurfaceEstimator>(SurfaceEstimator::Params{});
  }
}

void SlaveControl::tick(const TickInfo& t) noexcept {
  const int64_t now = clock_.now();
  const bool arm_ok = arm_faults_.check(arm_.update(now));
  // The safety rules come first: a stop is reported below as the motion's end.
  if (safety_.onTick(now, link_.lastHeardNs(), arm_.state(), arm_ok && !fts_faults_.faulted())
          .any()) {
    safetyHold(now);
  }
  if (pc_) observePort(arm_.state());
  if (track_.moving && !arm_.state().moving) {
    const bool arrived =
        (arm_.state().X_base_hand.p - track_.target.p).norm() <= kArrivedTolerance_m;
    sendMotionReport(arrived ? net::MotionEvent::kCompleted : net::MotionEvent::kStopped, now);
    track_.moving = false;
  }

  // Only the newest command matters; older ones in the ring are superseded. Engaged, the e-stop
  // refuses them all; held by the watchdog, or older than the link timeout (queued behind a
  // stall), they are stale and dropped.
  CommandArrival c;
  bool got = false;
  while (commands_.tryPop(c)) {
    const SafetySupervisor::Intake in = safety_.intake(c.received_ns, now);
    if (in == SafetySupervisor::Intake::kEStopRefused) {
      if ((c.cmd.flags & net::kCommandReportResult) != 0) {
        sendOutcome(net::MotionEvent::kRefused, c, now);
      }
      continue;
    }
    if (in == SafetySupervisor::Intake::kStale) continue;
    if (got) bump(commands_superseded_);
    got = true;
    newest_cmd_ = c;
  }
  if (got) {
    applyCommand(newest_cmd_, now);
  } else if (pc_ && pc_cmd_valid_) {
    // The budget and the contact change every tick: the servo's setpoint with them.
    (void)arm_.commandHandPose(servoSetpoint(pc_cmd_, arm_.state()), now);
  }
  const ArmState& st = arm_.state();
  hand_.write(st.X_base_hand);
  moving_.store(st.moving, std::memory_order_relaxed);
  motions_.store(st.motion_id, std::memory_order_relaxed);

  if (t.index % arm_state_divider_ == 0) sendArmState(st, now);
  if (t.index % fts_divider_ == 0) sampleAndSend(st);
}

// The supervisor stopped the arm: held where it is, reported to the master.
void SlaveControl::safetyHold(int64_t now) noexcept {
  arm_.hold(now);
  pc_cmd_valid_ = false;
  sendToMaster(safety_.state(), safety_states_sent_);
}

void SlaveControl::applyCommand(const CommandArrival& c, int64_t now) noexcept {
  const Pose before = arm_.state().X_base_hand;
  const bool wants_report = (c.cmd.flags & net::kCommandReportResult) != 0;
  // The safety rules first: a refused target never reaches the arm.
  if (safety_.check(c.cmd.X_base_hand, before.p) != SafetySupervisor::Refusal::kNone) {
    refuseCommand(c, now, wants_report);
    return;
  }
  if (arm_.state().moving) bump(commands_while_moving_);
  const CommandResult result = arm_.commandHandPose(
      pc_ ? servoSetpoint(c.cmd.X_base_hand, arm_.state()) : c.cmd.X_base_hand, now);
  if (pc_) {
    pc_cmd_ = c.cmd.X_base_hand;
    pc_cmd_valid_ = result == CommandResult::kAccepted || result == CommandResult::kUnchanged;
  }
  applied_seq_.store(c.seq, std::memory_order_relaxed);
  safety_.commanded(c.cmd.X_base_hand);
  switch (result) {
    case CommandResult::kAccepted: bump(commands_applied_); break;
    case CommandResult::kUnchanged:
      bump(commands_unchanged_);
      if (wants_report) sendOutcome(net::MotionEvent::kUnchanged, c, now);
      return;
    case CommandResult::kUnreachable:
    case CommandResult::kInvalid:
      bump(result == CommandResult::kUnreachable ? commands_unreachable_ : commands_invalid_);
      refuseCommand(c, now, wants_report);
      return;
  }
  // Servoing: every command is a setpoint, not a motion to report.
  if (p_.slave.mode == SlaveMode::kServo) return;
  const ArmState& st = arm_.state();
  const bool starts = !track_.moving || st.motion_id != track_.motion_id;
  if (starts) {
    track_.moving = true;
    track_.motion_id = static_cast<uint32_t>(st.motion_id);
    track_.replans = 0;
    track_.start_ns = now;
    track_.X_start = before;
  }
  ++track_.replans;
  track_.segment_ns = now;
  track_.p_segment = before.p;
  track_.target = c.cmd.X_base_hand;
  track_.L_mm = (c.cmd.X_base_hand.p - before.p).norm() * 1e3;
  track_.cmd = c;
  if (starts) sendMotionReport(net::MotionEvent::kStarted, now);
}

// A refused target is reported when asked, and once per refused target while streaming, so that
// the master's display learns the arm did not go there.
void SlaveControl::refuseCommand(const CommandArrival& c, int64_t now, bool wants_report) noexcept {
  if (wants_report || !have_refused_ ||
      !MotionPlanner::sameTarget(c.cmd.X_base_hand, last_refused_)) {
    sendOutcome(net::MotionEvent::kRefused, c, now);
  }
  have_refused_ = true;
  last_refused_ = c.cmd.X_base_hand;
}

void SlaveControl::sendMotionReport(net::MotionEvent event, int64_t now) noexcept {
  net::MotionReportMsg r;
  r.event = event;
  r.motion_id = track_.motion_id;
  r.command_seq = track_.cmd.seq;
  r.replans = track_.replans;
  r.command_sent_ns = track_.cmd.sent_ns;
  r.command_received_ns = track_.cmd.received_ns;
  r.motion_start_ns = track_.start_ns;
  r.segment_start_ns = track_.segment_ns;
  r.event_ns = now;
  r.X_start = track_.X_start;
  r.X_final = arm_.state().X_base_hand;
  r.p_segment_start = track_.p_segment;
  r.L_mm = track_.L_mm;
  sendToMaster(r, motion_reports_sent_);
}

// The outcome of a reporting command that started no motion.
void SlaveControl::sendOutcome(net::MotionEvent event, const CommandArrival& c,
                               int64_t now) noexcept {
  net::MotionReportMsg r;
  r.event = event;
  r.motion_id = track_.motion_id;
  r.command_seq = c.seq;
  r.command_sent_ns = c.sent_ns;
  r.command_received_ns = c.received_ns;
  r.motion_start_ns = r.segment_start_ns = r.event_ns = now;
  r.X_start = r.X_final = arm_.state().X_base_hand;
  r.p_segment_start = r.X_final.p;
  sendToMaster(r, motion_reports_sent_);
}

void SlaveControl::sendArmState(const ArmState& st, int64_t now) noexcept {
  net::ArmStateMsg m;
  m.sampled_ns = now;
  m.X_base_hand = st.X_base_hand;
  m.q = st.q;
  m.motion_id = static_cast<uint32_t>(st.motion_id);
  m.moving = st.moving;
  sendToMaster(m, arm_states_sent_);
}

// In the control thread's own sequence space, to whoever the master is.
void SlaveControl::sendToMaster(const net::Payload& payload, std::atomic<uint64_t>& sent) noexcept {
  net::PeerAddress to;
  if (!link_.master(to)) return;
  if (link_.sendTo(to, net::Header{net::typeOf(payload), ++control_seq_, clock_.now()}, payload)) {
    bump(sent);
  }
}

// Real-time safe.
void SlaveControl::observePort(const ArmState& st) noexcept {
  net::EnergyMsg e;
  if (master_energy_.readNew(energy_version_, e)) {
    pc_->remote(e.epoch, e.in_J, e.out_J, st.X_base_hand.p);
    // Only the epoch the controller holds says how the master renders.
    if (pc_->started() && e.epoch == pc_->epoch()) master_direct_ = e.direct_feedback;
  }
  pc_->observe(f_env_base_, st.X_base_hand.p);
}

// Real-time safe.
Pose SlaveControl::servoSetpoint(const Pose& cmd, const ArmState& st) noexcept {
  // local_model: the master renders its model's force, not this one. The servo tracks the hand:
  // the contact force the estimator measures along its normal is fed forward, so that the servo's
  // spring does not give way to it (the tool at the command, the force the surface's).
  if (estimator_ && !master_direct_) {
    if (!estimator_->inContact()) return cmd;
    const Vec3& n = estimator_->normal();
    const double f_n = std::clamp(f_env_base_.dot(n), 0.0, p_.safety.contact_stop_N);
    return {cmd.p - (f_n / p_.arm.servo_stiffness_N_per_m) * n, cmd.q};
  }
  return {pc_->setpoint(cmd.p, st.X_base_hand.p), cmd.q};
}

void SlaveControl::sampleAndSend(const ArmState& st) noexcept {
  const FtReading r = fts_.sample(clock_.now());
  // A faulted sensor's reading is not sent (the master fades the force); the next tick holds.
  if (!fts_faults_.check(r.status)) return;
  // Tare: average the first readings (arm at rest, free of contact) and remove that bias.
  if (tare_.samples < p_.fts.tare_samples) {
    tare_sum_.force_N += r.w_sensor.force_N;
    tare_sum_.torque_Nm += r.w_sensor.torque_Nm;
    if (++tare_.samples == p_.fts.tare_samples) {
      tare_.bias.force_N = tare_sum_.force_N / tare_.samples;
      tare_.bias.torque_Nm = tare_sum_.torque_Nm / tare_.samples;
    }
    tare_out_.write(tare_);
    return;
  }
  net::FtSampleMsg s;
  s.sample_index = ft_index_++;
  s.sensed_ns = r.sensed_ns;
  s.w_sensor.force_N = r.w_sensor.force_N - tare_.bias.force_N;
  s.w_sensor.torque_Nm = r.w_sensor.torque_Nm - tare_.bias.torque_Nm;
  s.R_base_sensor = st.X_base_sensor.q;
  s.contact = r.contact;
  for (int i = 0; i < 3; ++i) {
    last_force_N_[static_cast<size_t>(i)].store(s.w_sensor.force_N[i], std::memory_order_relaxed);
  }
  f_env_base_ = s.R_base_sensor * s.w_sensor.force_N;
  if (estimator_) estimator_->observe(f_env_base_, st.X_base_hand.p, r.sensed_ns);
  if (safety_.onForce(s.R_base_sensor * s.w_sensor.force_N)) safetyHold(clock_.now());

  // Sent the moment it is sensed, to whoever the master is.
  net::PeerAddress to;
  if (!link_.master(to)) {
    bump(ft_unsent_no_peer_);
    return;
  }
  if (link_.sendTo(to, net::Header{net::MsgType::kFtSample, ++ft_seq_, clock_.now()}, s)) {
    bump(ft_samples_sent_);
  }
  // The slave port's energies go with every sample, once the master's epoch is known.
  if (pc_ && pc_->started()) {
    const PortEnergy& pe = pc_->port();
    (void)link_.sendTo(to, net::Header{net::MsgType::kEnergy, ++energy_seq_, clock_.now()},
                       net::EnergyMsg{pc_->epoch(), false, pe.in_J, pe.out_J, r.sensed_ns});
  }
  if (estimator_ && estimator_->due(clock_.now())) {
    (void)link_.sendTo(to, net::Header{net::MsgType::kModelUpdate, ++model_seq_, clock_.now()},
                       estimator_->message(clock_.now()));
  }
}

double SlaveControl::forceN() const noexcept {
  Vec3 f;
  for (int i = 0; i < 3; ++i) f[i] = last_force_N_[static_cast<size_t>(i)].load();
  return f.norm();
}

nlohmann::json SlaveControl::json() const {
  Tare tare;
  (void)tare_out_.read(tare);
  return {{"commands_applied", commands_applied_.load()},
          {"commands_unchanged", commands_unchanged_.load()},
          {"commands_superseded", commands_superseded_.load()},
          {"commands_refused",
           {{"unreachable", commands_unreachable_.load()}, {"invalid", commands_invalid_.load()}}},
          {"ft_samples_sent", ft_samples_sent_.load()},
          {"ft_unsent_no_peer", ft_unsent_no_peer_.load()},
          {"tare",
           {{"samples", tare.samples},
            {"bias_N", {tare.bias.force_N[0], tare.bias.force_N[1], tare.bias.force_N[2]}}}},
          {"arm", {{"motions", motions_.load()}, {"moving", moving_.load()}}},
          {"devices", {{"arm", arm_faults_.json()}, {"fts", fts_faults_.json()}}},
          {"motion_reports_sent", motion_reports_sent_.load()},
          {"commands_while_moving", commands_while_moving_.load()},
          {"arm_states_sent", arm_states_sent_.load()},
          {"safety_states_sent", safety_states_sent_.load()}};
}

nlohmann::json SlaveControl::passivityJson() const {
  return pc_ ? pc_->json() : nlohmann::json();
}

nlohmann::json SlaveControl::estimatorJson() const {
  return estimator_ ? estimator_->json() : nlohmann::json();
}

}  // namespace tele::detail
