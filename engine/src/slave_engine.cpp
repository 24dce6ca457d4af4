#include "tele/engine/slave_engine.hpp"

#include <cmath>
#include <thread>

#include "link_security.hpp"
#include "side_common.hpp"
#include "slave_camera.hpp"
#include "slave_control.hpp"
#include "slave_link.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/version.hpp"
#include "tele/engine/safety_supervisor.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/rt_log.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele {

// The slave engine's wiring: its components, the threads that run them and the hand-offs between
// them.
//
//   control thread (or the host's, tick()):  SlaveControl: arm, safety, commands, FTS, reports
//   network-receive thread (io):             SlaveLink: datagrams, commands, pings, e-stop,
//                                            heartbeats; SlaveCamera's video socket
//   camera thread:                           SlaveCamera: capture, JPEG, fragments
//   single mode: one thread runs all of them in turn (cycle()).
struct SlaveEngine::Impl {
  Impl(const Profile& profile, RobotArm& a, ForceTorqueSensor& f, Camera* cam)
      : p(profile),
        arm(a),
        fts(f),
        single(profile.slave.threading.mode == ThreadingMode::kSingle),
        clock{msToNs(profile.slave.clock_offset_ms)},
        period_ns(static_cast<int64_t>(std::llround(1e9 / profile.slave.control_rate_hz))),
        camera(cam && profile.video.enabled ? std::make_unique<detail::SlaveCamera>(p, *cam, clock)
                                            : nullptr),
        security(profile, net::Role::kSlave),
        link(p, io, clock, {cmd_ring, safety, camera.get(), hand, applied_seq, master_energy}),
        control(p, arm, fts, clock, safety, link, cmd_ring, hand, applied_seq, master_energy,
                rtlog) {}

  // Single-thread mode: receive, control and camera in one tick, in that order. Only the control
  // step is a real-time section: Asio's poll and the JPEG encoder lock and allocate.
  int64_t singleTick(const TickInfo& t) noexcept {
    setRealtimeSection(false);
    io.poll();
    setRealtimeSection(true);
    control.tick(t);
    setRealtimeSection(false);
    if (camera && t.wake_ns >= next_frame_ns) {
      // On schedule; after a stall, a period from now rather than a burst of catch-up frames.
      next_frame_ns += frame_period_ns;
      if (next_frame_ns <= t.wake_ns) next_frame_ns = t.wake_ns + frame_period_ns;
      camera->captureTick();
    }
    setRealtimeSection(true);
    return 0;
  }

  // One control cycle, from the control thread or the host's (tick()).
  int64_t cycle(const TickInfo& t) noexcept {
    if (single) return singleTick(t);
    control.tick(t);
    return 0;
  }

  Profile p;
  RobotArm& arm;
  ForceTorqueSensor& fts;
  const bool single;
  detail::SideClock clock;
  const int64_t period_ns;
  RtLog rtlog;
  RtLogDrain drain;
  // The safety rules: the control loop's, but for the e-stop latch the receive thread writes.
  SafetySupervisor safety{p.safety, rtlog};

  // Hand-offs between the threads.
  SpscRing<detail::CommandArrival> cmd_ring{256};  // receive thread → control loop
  Mailbox<Pose> hand;                              // control loop → heartbeats, status
  std::atomic<uint32_t> applied_seq{0};            // control loop → heartbeats
  Mailbox<net::EnergyMsg> master_energy;           // receive thread → control loop (tdpa)

  // The receive thread's io (single mode: the one thread's); the camera's socket is on it too.
  asio::io_context io;
  net::Transport* transport = &net::udpTransport();
  std::unique_ptr<detail::SlaveCamera> camera;
  detail::LinkSecurity security;
  detail::SlaveLink link;
  detail::SlaveControl control;

  // Threads and the process's real-time set-up (start() and stop() only).
  std::thread net_thread;
  std::unique_ptr<PeriodicThread> control_thread;  // null when host-driven
  std::unique_ptr<PeriodicThread> camera_thread;
  bool host_driven = false;
  std::atomic<uint64_t> host_ticks{0};  // written by the host's thread
  int64_t frame_period_ns = 0;
  int64_t next_frame_ns = 0;  // single mode: the camera's next frame
  detail::ProcessHold hold;
  bool started = false;
  int64_t t_start_ns = 0;
  int64_t t_stop_ns = 0;
};

SlaveEngine::SlaveEngine(const Profile& profile, RobotArm& arm, ForceTorqueSensor& fts,
                         Camera* camera)
    : impl_(std::make_unique<Impl>(profile, arm, fts, camera)) {}

SlaveEngine::~SlaveEngine() {
  stop();
}

void SlaveEngine::start(Drive drive) {
  Impl& s = *impl_;
  if (s.started) return;
  if (s.t_start_ns != 0) throw Error("SlaveEngine runs once: construct a new one to start again");
  const Profile& p = s.p;
  const SlaveThreadingConfig& th = p.slave.threading;
  s.hold.cpus = effectiveCpus(p, "slave");
  s.link.open(*s.transport, s.security);
  s.hold.acquire(p);
  s.arm.open();
  try {
    s.fts.open();
  } catch (...) {
    s.arm.close();
    throw;
  }
  try {
    if (s.camera) {
      s.camera->open(s.io, s.link.pinnedMaster(),
                     s.security.session(detail::LinkSecurity::Channel::kVideo));
    }
  } catch (...) {
    s.fts.close();
    s.arm.close();
    throw;
  }
  s.hand.write(s.arm.state().X_base_hand);

  s.link.start();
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
          s.io, detail::rtConfig(p, "tele-s-net", th.receive_priority, s.hold.cpus));
    }
    s.frame_period_ns = static_cast<int64_t>(std::llround(1e9 / p.video.fps));
    s.next_frame_ns = nowNs();
    s.host_driven = drive == Drive::kHost;
    if (!s.host_driven) {
      s.control_thread = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, s.single ? "tele-s-single" : "tele-s-control", th.control_priority,
                           s.hold.cpus),
          s.period_ns, [&s](const TickInfo& t) { return s.cycle(t); });
    }
    s.drain.add(s.rtlog);
    s.drain.start();
    if (s.control_thread) s.control_thread->start();
    if (s.camera && !s.single) {
      // Rendering and encoding may allocate (libjpeg-turbo): not a real-time section.
      s.camera_thread = std::make_unique<PeriodicThread>(
          detail::rtConfig(p, "tele-s-camera", th.camera_priority, s.hold.cpus), s.frame_period_ns,
          [&s](const TickInfo&) {
            s.camera->captureTick();
            return int64_t{0};
          },
          false);
      s.camera_thread->start();
    }
  } catch (...) {
    if (s.control_thread) s.control_thread->stop();
    s.drain.stop();
    fail();
    throw;
  }
  s.t_start_ns = nowNs();
  s.hold.cpu.start();
  s.started = true;
}

void SlaveEngine::stop() {
  Impl& s = *impl_;
  if (!s.started) return;
  if (s.camera_thread) s.camera_thread->stop();
  if (s.control_thread) s.control_thread->stop();
  s.drain.stop();
  s.arm.hold(s.clock.now());
  s.io.stop();
  if (s.net_thread.joinable()) s.net_thread.join();
  s.link.close();
  if (s.camera) s.camera->close();
  s.fts.close();
  s.arm.close();
  s.t_stop_ns = nowNs();
  s.hold.cpu.stop();
  s.started = false;
}

void SlaveEngine::tick(int64_t now_ns) noexcept {
  Impl& s = *impl_;
  if (!s.host_driven || !s.started) return;
  // The host's thread is the control thread for this cycle: a real-time section, as tele's own.
  setRealtimeSection(true);
  const uint64_t index = s.host_ticks.load(std::memory_order_relaxed);
  (void)s.cycle(TickInfo{now_ns, now_ns, index});
  s.host_ticks.store(index + 1, std::memory_order_relaxed);
  setRealtimeSection(false);
}

void SlaveEngine::setTransport(net::Transport& transport) {
  Impl& s = *impl_;
  if (s.started || s.t_start_ns != 0) throw Error("setTransport() must come before start()");
  s.transport = &transport;
}

uint16_t SlaveEngine::controlPort() const {
  return impl_->link.localPort();
}

uint16_t SlaveEngine::videoPort() const {
  return impl_->camera ? impl_->camera->localPort() : 0;
}

SlaveStatus SlaveEngine::status() const {
  const Impl& s = *impl_;
  SlaveStatus st;
  st.link_state = s.link.state(s.clock.now());
  st.commands_received = s.link.commandsReceived();
  st.ft_samples_sent = s.control.ftSamplesSent();
  st.force_N = s.control.forceN();
  st.moving = s.control.moving();
  st.rejected = s.link.rejected();
  st.auth_rejected = s.security.authRejected();
  st.replay_rejected = s.security.replayRejected();
  Pose hand;
  if (s.hand.read(hand)) st.X_base_hand = hand;
  st.watchdog_stops = s.safety.watchdogStops();
  st.watchdog_resumes = s.safety.watchdogResumes();
  st.estop_engaged = s.safety.estop().engaged();
  st.safety_stops = s.safety.stops();
  st.last_stop = net::safetyStopName(s.safety.lastStop());
  st.device_faults = s.control.deviceFaults();
  return st;
}

// The metrics builder: the components' own parts placed where slave.json has always had them.
nlohmann::json SlaveEngine::metrics() const {
  const Impl& s = *impl_;
  const int64_t end = s.started ? nowNs() : s.t_stop_ns;
  const nlohmann::json link = s.link.json(s.clock.now());
  const nlohmann::json control = s.control.json();
  nlohmann::json j = {
      {"side", "slave"},
      {"version", {{"tele", versionString()}, {"git", gitRevision()}}},
      {"profile", s.p.profile.name},
      {"profile_source", s.p.profile.source},
      {"profile_resolved", profileJson(s.p)},
      {"duration_s", s.t_start_ns ? nsToS(end - s.t_start_ns) : 0.0},
      {"auth_rejected", s.security.authRejected()},
      {"replay_rejected", s.security.replayRejected()},
      {"security", s.security.metrics()},
      {"ft_send_failures", s.link.sendFailures()},
      {"threading",
       {{"mode", enumName(s.p.slave.threading.mode)},
        {"drive", s.host_driven ? "host" : "own_thread"},
        {"time_slice_us", s.p.slave.threading.time_slice_us},
        {"cpus", detail::cpuListText(s.hold.cpus)}}},
      {"cpu_percent", s.hold.cpu.percent()},
      {"link_state", link["link"]["state"]},
      {"watchdog_stops", s.safety.watchdogStops()},
      {"watchdog", s.safety.watchdogJson()},
      {"safety", s.safety.safetyJson()},
      {"rt_log_dropped", s.rtlog.dropped()},
  };
  for (const auto* part : {&link, &control}) {
    for (const auto& [k, v] : part->items()) {
      if (k != "safety_states_sent") j[k] = v;
    }
  }
  j["safety"]["safety_states_sent"] = control["safety_states_sent"];
  if (s.camera) {
    j["video"] = s.camera->metrics();
    j["jpeg_bytes_mean"] = j["video"]["jpeg_bytes_mean"];
    j["frames_sent"] = j["video"]["frames_sent"];
  }
  if (s.camera_thread) {
    j["camera_wake_latency_us"] = histogramJson(s.camera_thread->wakeLatencyNs().snapshot(), 1e3);
  }
  if (s.p.control.architecture != ControlArchitecture::kDirect) {
    j["tdpa"] = s.control.passivityJson();
  }
  if (s.p.control.architecture == ControlArchitecture::kLocalModel) {
    j["local_model"] = s.control.estimatorJson();
  }
  if (s.host_driven) j["control_ticks"] = s.host_ticks.load();
  if (s.control_thread) {
    const PeriodicThread& c = *s.control_thread;
    j["control_wake_latency_us"] = histogramJson(c.wakeLatencyNs().snapshot(), 1e3);
    j["control_ticks"] = c.ticks();
    j["control_missed_deadlines"] = c.missedDeadlines();
    j["realtime"] = s.hold.realtimeJson(c);
  }
  return j;
}

}  // namespace tele
