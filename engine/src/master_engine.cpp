#include "tele/engine/master_engine.hpp"

#include <cmath>

#include "master_impl.hpp"
#include "tele/core/counter.hpp"
#include "tele/core/error.hpp"

namespace tele {

MasterEngine::Impl::Impl(const Profile& profile, HapticDevice& device)
    : p(profile),
      dev(device),
      period_ns(static_cast<int64_t>(std::llround(1e9 / profile.master.haptic_rate_hz))),
      single(profile.threading.mode == ThreadingMode::kSingle),
      render_every(std::max<uint64_t>(
          1, static_cast<uint64_t>(
                 std::llround(profile.master.haptic_rate_hz / profile.video.render_hz)))),
      gate(profile.sync.mode, profile.sync.deadband_mm * 1e-3),
      vr(profile, clock),
      security(profile, net::Role::kMaster),
      link(p, io, {ft_ring, clock, vr, feed, slave_energy, slave_model}),
      anchor(p, link.slaveHand(), rtlog),
      force(p, device.maxForceN(), period_ns, ft_ring, clock, feed.haptic, rtlog) {
  if (p.video.enabled) video = std::make_unique<detail::MasterVideo>(p, clock, feed.shown_hand);
  if (p.control.architecture != ControlArchitecture::kDirect) {
    const bool model = p.control.architecture == ControlArchitecture::kLocalModel;
    passivity = std::make_unique<detail::MasterPassivity>(detail::MasterPassivity::Params{
        p.master.position_scale, p.master.force_scale, static_cast<double>(period_ns) * 1e-9,
        detail::MasterPassivity::Params{}.velocity_hz, model ? kModelDebtDamping_Ns_per_m : 0.0});
    force.usePassivity(passivity.get());
  }
  if (p.control.architecture == ControlArchitecture::kLocalModel) {
    local_model = std::make_unique<detail::LocalModel>(p);
    // The model is passive while what it gives the hand stays within what the hand put in.
    passivity->useLocalBudget(true);
  }
}

int64_t MasterEngine::Impl::cycle(const TickInfo& t) noexcept {
  return single ? singleTick(t) : hapticTick(t);
}

// Everything on one thread in arrival order: receive (both sockets, timers), the haptic servo,
// then decode (one time slice, or the whole frame) and render when due. Only the servo is a
// real-time section: Asio's poll locks and libjpeg allocates.
int64_t MasterEngine::Impl::singleTick(const TickInfo& t) noexcept {
  setRealtimeSection(false);
  io.poll();
  setRealtimeSection(true);
  const int64_t shift = hapticTick(t);
  setRealtimeSection(false);
  link.afterCommand();
  if (video) {
    const int slice_us = p.threading.time_slice_us;
    (void)video->decodeStep(slice_us > 0 ? nowNs() + int64_t{slice_us} * 1000 : INT64_MAX);
  }
  if (t.index % render_every == 0) renderTick();
  setRealtimeSection(true);
  return shift;
}

void MasterEngine::Impl::renderTick() noexcept {
  Pose shown;
  if (vr.step(nowNs(), shown)) feed.shown_hand.write(shown);
  if (video) video->renderTick();
}

// One servo tick: device in, command out (while anchored), newest FT sample rendered.
// Real-time safe.
int64_t MasterEngine::Impl::hapticTick(const TickInfo& t) noexcept {
  const int64_t now = t.wake_ns;
  const HapticSample hs = dev.read(now);
  const bool dev_ok = read_faults.check(hs.status);
  const detail::AnchoredMapping::Step s =
      anchor.step(hs, {dev_ok, link.estopActive(), link.resumeGuard(), now, link.lastHeardNs()});
  if (s.reanchored) {
    gate.reset(s.anchor);
    vr.resync();
    // A new epoch of the channel's energies: the slave restarts its accounting when it hears it.
    if (passivity) {
      energy_epoch = detail::nextEpoch(energy_epoch);
      passivity->restart(energy_epoch, hs.X_device_stylus.p);
    }
  }
  if (passivity) {
    net::EnergyMsg e;
    if (slave_energy.readNew(energy_version, e)) passivity->remote(e.epoch, e.in_J, e.out_J);
    if (!energy_silence_logged && !local_model &&
        passivity->ticksWithoutRemote() > kEnergySilenceTicks) {
      energy_silence_logged = true;
      rtlog.warn(
          "tdpa: no port energies from the slave for {} ticks: does it run "
          "control.architecture = \"tdpa\"? The force along the stylus's motion is cut",
          kEnergySilenceTicks);
    }
  }
  if (local_model) {
    net::ModelUpdateMsg m;
    if (slave_model.readNew(model_version, m)) (void)local_model->offer(m, now);
    // A refused estimate: the measured force under the slave's energies' budget, as tdpa. Each
    // switch is a new epoch: the two budgets account for different ports' flows.
    if (passivity->localBudget() == local_model->fallback()) {
      passivity->useLocalBudget(!local_model->fallback());
      energy_epoch = detail::nextEpoch(energy_epoch);
      passivity->restart(energy_epoch, hs.X_device_stylus.p);
    }
    force.renderLocal(!local_model->fallback(), local_model->force(s.target.p, s.anchored, now));
  }
  if (s.anchored) {
    feed.hand_target.write(s.target);
    if (t.index % static_cast<uint64_t>(p.master.command_divider) == 0) {
      commandTick(s.target, hs.buttons, now);
    }
  }
  return force.tick(t, dev_ok, dev, hs.X_device_stylus.p);
}

// The sync mode's gate decides what goes out; the display stage hears of every command sent.
// Real-time safe.
void MasterEngine::Impl::commandTick(const Pose& target, uint32_t buttons, int64_t now) noexcept {
  const CommandGate::Decision d = gate.onTick(target, now, vr.outcomeSeq());
  if (d.send) {
    const int64_t sent_ns = nowNs();
    const uint32_t flags = d.gated ? net::kCommandReportResult : 0;
    if (!link.send(net::Header{net::MsgType::kCommand, ++command_seq, sent_ns},
                   net::CommandMsg{d.target, buttons, flags})) {
      if (command_fail_logged++ == 0) rtlog.warn("command send failed (seq {})", command_seq);
      // Not on its way (a full socket buffer): blocking tries again next tick.
      vr.setBusy(gate.busy());
      if (d.gated) gate.unsent(d);
      return;
    }
    bump(commands_sent);
    vr.commandSent(command_seq, sent_ns, d.target, d.changed);
    // The master port's energies go with every command (the previous tick's work: this tick's
    // force is not written yet).
    if (passivity) {
      const detail::PortEnergy& pe = passivity->port();
      (void)link.send(net::Header{net::MsgType::kEnergy, ++energy_seq, sent_ns},
                      net::EnergyMsg{passivity->epoch(), local_model && local_model->fallback(),
                                     pe.in_J, pe.out_J, now});
    }
    if (d.gated) {
      // Busy until the outcome; a lost report ends it after the predicted round trip and motion
      // plus sync.blocking_timeout_ms.
      net::ClockEstimate ce;
      const int64_t rtt = clock.read(ce) && ce.valid ? ce.rtt_ns : 0;
      const double L_mm = (d.target.p - d.from.p).norm() * 1e3;
      gate.sent(command_seq,
                sent_ns + rtt + sToNs(vr.model().timeS(L_mm)) + msToNs(p.sync.blocking_timeout_ms));
      bump(commands_gated);
    }
  }
  vr.setBusy(gate.busy());
  commands_refused.store(gate.refused(), std::memory_order_relaxed);
  gate_timeouts.store(gate.timeouts(), std::memory_order_relaxed);
}

MasterEngine::MasterEngine(const Profile& profile, HapticDevice& device)
    : impl_(std::make_unique<Impl>(profile, device)) {}

MasterEngine::~MasterEngine() {
  stop();
}

void MasterEngine::start(Drive drive) {
  Impl& m = *impl_;
  if (m.started) return;
  if (m.t_start_ns != 0) throw Error("MasterEngine runs once: construct a new one to start again");
  const Profile& p = m.p;
  const ThreadingConfig& th = p.threading;
  m.hold.cpus = effectiveCpus(p, "master");

  m.link.open(*m.transport, m.security);
  if (m.video) {
    const net::PeerAddress video_peer =
        p.link.enabled ? net::resolvePeer(p.link.host, p.link.master_video_port, "link video")
                       : net::resolvePeer(p.net.slave_host, p.net.slave_video_port, "slave video");
    // Single mode: the video socket is polled by the one thread, with the control socket.
    m.video->open(m.single ? m.io : m.video_io, video_peer,
                  m.security.session(detail::LinkSecurity::Channel::kVideo));
  }
  m.hold.acquire(p);
  m.dev.open();

  m.link.start();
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
          m.io, detail::rtConfig(p, "tele-m-net", th.receive_priority, m.hold.cpus));
      if (m.video) {
        m.video_thread = detail::startIoThread(
            m.video_io, detail::rtConfig(p, "tele-m-video", th.video_priority, m.hold.cpus));
        m.decode_thread = detail::startThread(
            detail::rtConfig(p, "tele-m-decode", th.decode_priority, m.hold.cpus),
            [&m] { m.video->decodeLoop(m.p.threading.time_slice_us); });
      }
      // The render stage runs with or without video: the VR arm is always displayed.
      m.render = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, "tele-m-render", th.render_priority, m.hold.cpus),
          static_cast<int64_t>(std::llround(1e9 / p.video.render_hz)), [&m](const TickInfo&) {
            m.renderTick();
            return int64_t{0};
          });
      m.render->start();
    }
    m.host_driven = drive == Drive::kHost;
    if (!m.host_driven) {
      m.haptic = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, m.single ? "tele-m-single" : "tele-m-haptic", th.haptic_priority,
                           m.hold.cpus),
          m.period_ns, [&m](const TickInfo& t) { return m.cycle(t); });
    }
    m.drain.add(m.rtlog);
    m.drain.start();
    if (m.haptic) m.haptic->start();
  } catch (...) {
    fail();
    throw;
  }
  m.t_start_ns = nowNs();
  m.hold.cpu.start();
  m.started = true;
}

void MasterEngine::stop() {
  Impl& m = *impl_;
  if (!m.started) return;
  if (m.haptic) m.haptic->stop();
  if (m.render) m.render->stop();
  if (m.video) m.video->stopDecodeLoop();
  if (m.decode_thread.joinable()) m.decode_thread.join();
  m.io.stop();
  m.video_io.stop();
  if (m.net_thread.joinable()) m.net_thread.join();
  if (m.video_thread.joinable()) m.video_thread.join();
  m.link.close();
  if (m.video) m.video->close();
  m.drain.stop();
  m.dev.writeForce(Vec3::Zero(), nowNs());
  m.dev.close();
  m.t_stop_ns = nowNs();
  m.hold.cpu.stop();
  m.started = false;
}

int64_t MasterEngine::tick(int64_t now_ns) noexcept {
  Impl& m = *impl_;
  if (!m.host_driven || !m.started) return 0;
  // The host's thread is the haptic thread for this cycle: a real-time section, as tele's own.
  setRealtimeSection(true);
  const uint64_t index = m.host_ticks.load(std::memory_order_relaxed);
  const int64_t shift = m.cycle(TickInfo{now_ns, now_ns, index});
  m.host_ticks.store(index + 1, std::memory_order_relaxed);
  setRealtimeSection(false);
  return shift;
}

uint32_t MasterEngine::sendCameraControl(net::CameraControlMsg control) {
  Impl& m = *impl_;
  if (!m.started) return 0;
  control.control_id = m.camera_control_id.fetch_add(1) + 1;
  // Its own sequence space: the receive thread's counters are not ours.
  return m.link.send(net::Header{net::MsgType::kCameraControl, control.control_id, nowNs()},
                     control)
             ? control.control_id
             : 0;
}

uint32_t MasterEngine::requestEStop(bool engage) {
  Impl& m = *impl_;
  return m.link.requestEStop(engage, m.started);
}

void MasterEngine::setTransport(net::Transport& transport) {
  Impl& m = *impl_;
  if (m.started || m.t_start_ns != 0) throw Error("setTransport() must come before start()");
  m.transport = &transport;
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
  return impl_->link.localPort();
}

}  // namespace tele
