// The master's metrics builder: status() for the live line (one thread at a time), metrics() for
// master.json (any thread, while the engine runs too). Both read the components only through
// their any-thread accessors: atomics, histograms, mailboxes and VrSync's append-only records.
#include "master_impl.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/version.hpp"

namespace tele {

MasterStatus MasterEngine::status() {
  Impl& m = *impl_;
  MasterStatus s;
  const HistogramSnapshot snap = m.force.ftDelayNs().snapshot();
  const HistogramSnapshot win = snap.since(m.status_snap);
  m.status_snap = snap;
  s.ft_delay_ms_p50 = win.percentile(50) / 1e6;
  s.ft_delay_ms_p99 = win.percentile(99) / 1e6;
  s.ft_samples = win.count;
  s.force_N = m.force.forceN().norm();
  net::ClockEstimate ce;
  if (m.clock.read(ce) && ce.valid) {
    s.clock_synced = true;
    s.rtt_ms = nsToMs(ce.rtt_ns);
    s.clock_offset_ms = nsToMs(ce.offset_ns);
  }
  const int64_t now = nowNs();
  s.link_state = m.link.state(now);
  const int64_t sensed = m.force.newestSensedNs();
  s.ft_age_ms = sensed ? nsToMs(now - sensed) : 0.0;
  s.ft_lost = m.link.ftStream().lost();
  s.reanchors = m.anchor.reanchors();
  s.threading = m.p.threading.mode;
  s.architecture = m.p.control.architecture;
  if (m.local_model) {
    const detail::ShownSurface surface = m.local_model->shown();
    s.model_normal = surface.normal;
    s.model_point = surface.point - m.p.world.tip_radius_m * surface.normal;
    s.model_stiffness_N_per_m = surface.stiffness_N_per_m;
    s.model_confidence = surface.confidence;
    s.model_fallback = surface.fallback;
  }
  if (m.video) {
    s.frames_decoded = m.video->framesDecoded();
    const HistogramSnapshot vs = m.video->latencyNs().snapshot();
    s.video_latency_ms_p50 = vs.since(m.status_video_snap).percentile(50) / 1e6;
    m.status_video_snap = vs;
  }
  s.camera_valid = m.link.cameraState(s.camera);
  s.sync = m.vr.status();
  s.commands_refused = m.commands_refused.load(std::memory_order_relaxed);
  s.estop_requested = m.link.estopRequested();
  net::SafetyStateMsg ss;
  if (m.link.safetyState(ss)) {
    s.safety_valid = true;
    s.estop_engaged = ss.estop_engaged;
    s.slave_safety_stops = ss.stops;
    s.slave_last_stop = net::safetyStopName(ss.last_stop);
  }
  return s;
}

nlohmann::json MasterEngine::metrics() const {
  const Impl& m = *impl_;
  const int64_t end = m.started ? nowNs() : m.t_stop_ns;
  const nlohmann::json force = m.force.json();
  const nlohmann::json link = m.link.json(end);
  const FtStreamAccounting& stream = m.link.ftStream();
  nlohmann::json j = {
      {"side", "master"},
      {"version", {{"tele", versionString()}, {"git", gitRevision()}}},
      {"profile", m.p.profile.name},
      {"profile_source", m.p.profile.source},
      {"profile_resolved", profileJson(m.p)},
      {"duration_s", m.t_start_ns ? nsToS(end - m.t_start_ns) : 0.0},
      {"ft_delay_ms", histogramJson(m.force.ftDelayNs().snapshot(), 1e6)},
      {"ft_samples_received", stream.accepted()},
      {"ft_samples_lost", stream.lost()},
      {"ft_samples_out_of_order", stream.outOfOrder()},
      {"ft_samples_superseded", force["ft_samples_superseded"]},
      {"ft_delay_unrecorded", force["ft_delay_unrecorded"]},
      {"ft_samples_unsynced", force["ft_samples_unsynced"]},
      {"ft_ring_overflow", link["ft_ring_overflow"]},
      {"ft_stream_resets", stream.resets()},
      {"ft_stale_fades", force["ft_stale_fades"]},
      {"reanchors", m.anchor.reanchors()},
      {"link_state", enumName(m.link.state(end))},
      {"device", {{"read", m.read_faults.json()}, {"write", force["device_write"]}}},
      {"watchdog",
       {{"ft_stale_fades", force["ft_stale_fades"]},
        {"fade_ms", force["fade_ms"]},
        {"reanchors", m.anchor.reanchors()},
        {"slave_resume_guards", m.anchor.resumeGuards()},
        {"ft_stale_ms", m.p.safety.ft_stale_ms},
        {"link_timeout_ms", m.p.safety.link_timeout_ms}}},
      {"commands_sent", m.commands_sent.load()},
      {"auth_rejected", m.security.authRejected()},
      {"replay_rejected", m.security.replayRejected()},
      {"security", m.security.metrics()},
      {"command_send_failures", m.link.sendFailures()},
      {"force", force["force"]},
      {"link", link["link"]},
      {"rejected", link["rejected"]},
      {"phase_align", force["phase_align"]},
      {"rt_log_dropped", m.rtlog.dropped()},
      {"threading",
       {{"mode", enumName(m.p.threading.mode)},
        {"drive", m.host_driven ? "host" : "own_thread"},
        {"time_slice_us", m.p.threading.time_slice_us},
        {"cpus", detail::cpuListText(m.hold.cpus)}}},
      {"master_cpu_percent", m.hold.cpu.percent()},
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
  if (m.link.cameraState(cs)) {
    j["camera"] = {{"pan_rad", cs.pan_rad},
                   {"tilt_rad", cs.tilt_rad},
                   {"hfov_rad", cs.hfov_rad},
                   {"follow_hand", cs.follow_hand},
                   {"last_control_id", cs.last_control_id},
                   {"frames_sent", cs.frames_sent}};
  }
  net::SafetyStateMsg ss;
  const bool have_ss = m.link.safetyState(ss);
  j["safety"] = {
      {"force_clamped", force["force"]["clamped"]},
      {"force_rate_limited", force["force"]["rate_limited"]},
      {"force_step_max_N", force["force_step_max_N"]},
      {"max_force_N", m.p.master.max_force_N},
      {"max_force_rate_N_per_s", m.p.master.max_force_rate_N_per_s},
      {"estop_requested", m.link.estopRequested()},
      {"estop_requests", link["estop_requests"]},
      {"estop_resends", link["estop_resends"]},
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
  if (m.host_driven) j["haptic_ticks"] = m.host_ticks.load();
  if (m.haptic) {
    j["haptic_wake_latency_us"] = histogramJson(m.haptic->wakeLatencyNs().snapshot(), 1e3);
    j["haptic_ticks"] = m.haptic->ticks();
    j["haptic_missed_deadlines"] = m.haptic->missedDeadlines();
    j["realtime"] = m.hold.realtimeJson(*m.haptic);
  }
  if (m.passivity) j["tdpa"] = m.passivity->json();
  if (m.local_model) j["local_model"] = m.local_model->json();
  return j;
}

}  // namespace tele
