// The master side as a library: the operator's haptic device in, commands out to the slave, the
// slave's force-torque samples back onto the operator's hand.
//
// Threads (all created by start(), joined by stop()):
//   haptic   periodic at master.haptic_rate_hz (SCHED_FIFO): reads the device, maps the stylus
//            to a hand target, sends the command the sync mode's gate lets through
//            (CommandGate), takes the newest FT sample from the receive ring, maps it to a
//            device force, writes it and stamps that moment; real-time safe after start (no
//            allocation, lock, blocking call or exception).
//   net-rx   Asio on the control socket: decodes and validates every datagram, pushes FT
//            samples (in order only) into the SPSC ring, motion reports and arm states into the
//            display's rings, keeps the slave's safety state, answers clock sync, tracks the
//            link; sends heartbeats (with the e-stop request until the slave agrees) and clock
//            pings on timers.
//   video-rx Asio on the video socket: reassembles frames, queues them for the decoder.
//   decode   decodes the newest queued JPEG into a preallocated frame pool; asleep when idle.
//   render   periodic at video.render_hz: the VR arm's displayed pose (VrSync, sync.mode), then
//            the newest frame composed with the VR arm view (headless), or handed to a display
//            (enableDisplay(): the operator window reads display() on its own thread); runs
//            with video off too.
//   rt-log   drains the haptic thread's lock-free log ring.
// That is threading.mode = "multi". With "single", one thread (at the haptic rate) does it all
// in arrival order: receive both sockets, servo the haptic device, decode (a time slice of
// threading.time_slice_us, or whole frames with 0), render when due: the paper's method.
//
// An integrator constructs it with its own HapticDevice and a Profile, and reads metrics():
//
//   tele::MasterEngine master(profile, my_device);
//   master.start();
//   ... master.status() ...
//   master.stop();
//   nlohmann::json m = master.metrics();
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tele/config/profile.hpp"
#include "tele/drivers/haptic_device.hpp"
#include "tele/drivers/operator_view.hpp"
#include "tele/engine/display_feed.hpp"
#include "tele/engine/drive.hpp"
#include "tele/engine/vr_sync.hpp"
#include "tele/net/datagram_channel.hpp"
#include "tele/net/wire.hpp"

namespace tele {

// A live summary for status lines (over the last status() call's window).
struct MasterStatus {
  double ft_delay_ms_p50 = 0.0;  // window since the previous status() call
  double ft_delay_ms_p99 = 0.0;
  uint64_t ft_samples = 0;  // in the window
  double force_N = 0.0;     // magnitude of the force being rendered
  double rtt_ms = 0.0;
  double clock_offset_ms = 0.0;
  bool clock_synced = false;
  LinkState link_state = LinkState::kConnecting;
  double ft_age_ms = 0.0;  // age of the newest FT sample (master clock)
  uint64_t ft_lost = 0;    // since start
  uint64_t reanchors = 0;  // link losses that dropped the mapping's anchor, since start
  ThreadingMode threading = ThreadingMode::kMulti;
  uint64_t frames_decoded = 0;           // since start
  double video_latency_ms_p50 = 0.0;     // capture to composed, window
  bool camera_valid = false;             // a camera state has arrived
  net::CameraStateMsg camera;            // the slave camera's newest state
  VrSyncStatus sync;                     // the VR arm's synchronisation (sync.mode)
  uint64_t commands_refused = 0;         // blocking: operator input refused while busy, since start
  bool estop_requested = false;          // requestEStop(true) is the standing request
  bool safety_valid = false;             // a safety state has arrived from the slave
  bool estop_engaged = false;            // the slave's latched e-stop, as it reports it
  uint64_t slave_safety_stops = 0;       // the slave held the arm for safety this often (wraps)
  std::string slave_last_stop = "none";  // why it last did (net::safetyStopName)
  ControlArchitecture architecture = ControlArchitecture::kDirect;
  // local_model: the surface the force is rendered from (base frame, on the surface: the tool
  // tip's radius below the plane its centre meets), its stiffness, the slave's confidence in the
  // estimate, and whether the master renders the measured force instead (an estimate refused).
  Vec3 model_point = Vec3::Zero();
  Vec3 model_normal = Vec3::UnitZ();
  double model_stiffness_N_per_m = 0.0;
  double model_confidence = 0.0;
  bool model_fallback = false;
};

class MasterEngine {
 public:
  // `device` must outlive the engine. Throws tele::ConfigError on inconsistent settings.
  MasterEngine(const Profile& profile, HapticDevice& device);
  ~MasterEngine();
  MasterEngine(const MasterEngine&) = delete;
  MasterEngine& operator=(const MasterEngine&) = delete;

  // Opens the device, binds the socket, starts the threads; with Drive::kHost no haptic thread
  // (drive.hpp): the caller's loop calls tick(). An engine runs once: start() after stop() throws
  // tele::Error. Throws tele::Error (port in use, device refused, enforced real-time request
  // refused). Not real-time.
  void start(Drive drive = Drive::kOwnThread);
  // Host-driven (start(Drive::kHost)): one haptic cycle now, on the caller's thread, at
  // master.haptic_rate_hz; `now_ns` is nowNs() (this process's monotonic clock). One thread
  // calls it, between start() and stop(). Returns the phase shift (ns) the phase aligner asks
  // of the loop (master.phase_align): a host that can move its period's phase may apply it.
  // Real-time safe in multi mode; in single mode as the single-thread tick (drive.hpp).
  int64_t tick(int64_t now_ns) noexcept;
  // Stops and joins all threads, releases the device. Idempotent.
  void stop();

  // Live view; from one (non-real-time) thread at a time; allocates.
  [[nodiscard]] MasterStatus status();
  // Every metric as JSON, from any thread, while the engine runs too (every figure is read from
  // an atomic, a histogram or a mailbox its thread publishes); final after stop(). Allocates.
  [[nodiscard]] nlohmann::json metrics() const;
  // The local port of the control socket (after start()).
  [[nodiscard]] uint16_t controlPort() const;
  // The local port of the video socket (after start(); 0 with video.enabled false).
  [[nodiscard]] uint16_t videoPort() const;

  // Sends a camera control (zoom, pan/tilt, follow-hand) to the slave's camera; returns its
  // control id (echoed in status().camera.last_control_id once applied), 0 when not running or
  // not sent. Any thread (calls may overlap each other and status()), but not concurrently with
  // start() or stop(); not for the haptic loop.
  uint32_t sendCameraControl(net::CameraControlMsg control);

  // Engages (true) or clears (false) the slave's latched e-stop: engaged, the slave holds the
  // arm and refuses every command until a clear. The haptic loop stops commanding at once and,
  // once cleared, re-anchors to the pose the slave reports (no jump). The request is sent now
  // and with every heartbeat until the slave's safety state agrees; status().estop_engaged is
  // the slave's word. Returns the request id. Any thread (as sendCameraControl); not for the
  // haptic loop.
  uint32_t requestEStop(bool engage);

  // Before start(): the control channel comes from `transport` (which must outlive the engine)
  // instead of a UDP socket, e.g. a net::SimNetwork for a lockstep session on virtual time
  // (tools/lockstep.hpp). The video channel stays on UDP. Throws tele::Error after start().
  void setTransport(net::Transport& transport);
  // Before start(): the render stage hands camera frames to display() instead of composing them
  // headless (the operator window does this). Throws tele::Error after start().
  void enableDisplay();
  // What a display thread reads: the newest frame (after enableDisplay()), the VR arm's displayed
  // hand, the commanded target, the real arm's state and the haptic loop's live values. One
  // display thread takes frames; the mailboxes may be read by any. Valid for the engine's
  // lifetime.
  [[nodiscard]] DisplayFeed& display();

  // What the display shows the operator (the VR arm's hand, the busy indicator), for a simulated
  // operator that watches it (ScriptedOperator::watch). Valid for the engine's lifetime.
  [[nodiscard]] const OperatorView& operatorView() const;

 public:
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace tele
