// Profiles: one named, versioned TOML file describes a whole session (link, both sides, devices),
// so tele-demo, tele-master, tele-slave and tele-link all read the same one.
//
// Profiles live in config/profiles/ and are also compiled into the binaries, so `--profile
// default` works with no file around. Any key may be overridden with `--set section.key=value`.
// Every key is declared once in a schema (type, range, destination field); an unknown key, a
// wrong type or an out-of-range value is refused with a ConfigError that names the key and the
// file, before anything starts. Keys absent from a profile keep the engine defaults below,
// which are the values of the `default` profile.
//
//   tele::Profile p = tele::loadProfile("default", {"link.delay_ms=20"});
//   double d = p.link.to_slave.delay_ms;
#pragma once

#include <array>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "tele/config/modes.hpp"
#include "tele/core/types.hpp"
#include "tele/net/link_emulator.hpp"

namespace tele {

struct ProfileInfo {
  std::string name = "default";
  int version = 1;
  std::string description = "Simulated devices on loopback over an emulated 1000 km link";
  std::string source;  // file path or "embedded:NAME"; set by the loader
};

// The default profile's link in each direction: 5 ms one way with 0.5 ms jitter.
inline net::LinkDirectionParams defaultLinkDirection() {
  net::LinkDirectionParams d;
  d.delay_ms = 5.0;
  d.jitter_ms = 0.5;
  return d;
}

struct LinkConfig {
  bool enabled = true;                 // false: the master talks to the slave directly
  std::string host = "127.0.0.1";      // where tele-link listens
  uint16_t master_port = 47020;        // master-facing port of the control channel
  uint16_t master_video_port = 47021;  // master-facing port of the video channel
  uint64_t seed = 1;
  int priority = 70;             // relay thread, SCHED_FIFO
  bool control_priority = true;  // control datagrams pass the bandwidth bottleneck before video
  std::vector<int> cpus;  // empty: any CPU but the master's threading.cpus (see effectiveCpus)
  // Resolved per direction from the [link] keys and their [link.to_slave] / [link.to_master]
  // overrides.
  net::LinkDirectionParams to_slave = defaultLinkDirection();
  net::LinkDirectionParams to_master = defaultLinkDirection();
};

struct NetConfig {
  std::string slave_host = "127.0.0.1";
  uint16_t slave_control_port = 47010;
  std::string master_host = "127.0.0.1";  // the master binds here
  uint16_t master_control_port = 0;       // 0: any free port
  uint16_t slave_video_port = 47011;      // the slave's camera stream leaves from here
  uint16_t master_video_port = 0;         // the master receives video here; 0: any free port
  double heartbeat_ms = 20.0;
  double clock_sync_ms = 100.0;
  // link_timeout_ms moved to [safety] (SafetyConfig::link_timeout_ms).
};

// The watchdog and the safety limits, [safety] (docs/safety.md).
//   link_timeout_ms: nothing valid from the peer for this long: link state "down"; the slave
//                    holds the arm (the watchdog), the master drops its mapping's anchor.
//   ft_stale_ms:     the newest FT sample arrived this long ago: the master fades the force to
//                    zero within 10 ms.
//   workspace_*_m:   the box (base frame) the hand's commanded and measured positions stay in;
//                    commands outside are refused, an arm found outside is held.
//   max_*_speed_*:   the slave plans no motion faster and holds the arm if it measures faster.
//   contact_stop_N:  a tared contact force above this holds the arm; commands that press further
//                    into the contact are refused until it has eased.
struct SafetyConfig {
  double link_timeout_ms = 100.0;
  double ft_stale_ms = 50.0;
  std::array<double, 3> workspace_min_m{-0.3, -0.6, 0.0};
  std::array<double, 3> workspace_max_m{0.9, 0.6, 1.0};
  double max_hand_speed_m_per_s = 0.5;
  double max_joint_speed_rad_per_s = 2.0;
  double contact_stop_N = 40.0;
};

struct RealtimeSettings {
  bool enforce = false;  // a refused priority, affinity or mlockall is fatal
  bool lock_memory = true;
  int cpu_dma_latency_us = 0;  // PM QoS limit on CPU idle exit latency; -1: no request
};

// How the master processes what it receives (the paper's policy switch), [threading].
//   single: one thread does everything in arrival order: receive, reassemble, decode, haptic
//           servo, render; time_slice_us bounds one non-haptic step before the haptic device is
//           serviced again (0: whole frames, as the paper did).
//   multi:  dedicated haptic, network-receive, video-receive, decode and render threads joined
//           by SPSC rings, each blocking when it has nothing to do; time_slice_us is how long
//           the decode thread runs before it yields the CPU (0: whole frames).
// Priorities are SCHED_FIFO (0: SCHED_OTHER). In single mode the one thread has haptic_priority.
struct ThreadingConfig {
  ThreadingMode mode = ThreadingMode::kMulti;
  int time_slice_us = 0;
  std::vector<int> cpus;  // every thread of the master; empty: any CPU
  int haptic_priority = 80;
  int receive_priority = 70;  // control socket: FT samples, clock sync
  int video_priority = 50;    // video socket: fragments, reassembly
  int render_priority = 40;
  int decode_priority = 30;
};

// The slave's counterpart, [slave.threading]: single runs control, receive and the camera
// (capture, encode, send) on one thread; multi gives each its own. The camera step is whole
// frames in either mode; time_slice_us is kept for symmetry and reported.
struct SlaveThreadingConfig {
  ThreadingMode mode = ThreadingMode::kMulti;
  int time_slice_us = 0;
  std::vector<int> cpus;  // empty: any CPU but the master's threading.cpus (see effectiveCpus)
  int control_priority = 80;
  int receive_priority = 70;
  int camera_priority = 0;  // SCHED_OTHER: rendering and encoding yield to everything else
};

// The camera stream, [video]: the slave captures and encodes, the master decodes and renders.
struct VideoConfig {
  bool enabled = true;
  int width = 1280;
  int height = 720;
  double fps = 10.0;  // 0.5..60, fractional allowed
  int quality = 90;   // JPEG 1..100
  bool follow_hand = true;
  double render_hz = 60.0;          // master's compositor rate
  int reassembly_slots = 4;         // frames being reassembled at once
  double frame_timeout_ms = 500.0;  // an incomplete frame is dropped after this long
};

// A latency sweep's grid, [sweep]: read by tele-sweep (tools/).
struct SweepConfig {
  std::vector<std::string> grid;  // "key=v1,v2,..." per axis; "resolution=WxH,..." sets both
  double duration_s = 10.0;       // per run
  int repeats = 1;
};

// Synchronising the master's VR arm with the real one, [sync] (docs/sync.md).
//   off:        commands stream; the VR arm shows the commanded pose at once (no synchronisation).
//   blocking:   the paper's method: one command at a time, the next only once the real arm has
//               reported completion; the VR arm animates over Tvr + t so that it arrives with the
//               real one; operator input while busy is refused and counted.
//   predictive: commands stream; the VR arm shows the predicted state of the real arm (the
//               commanded trajectory delayed by Ttr and paced by the motion model).
// The motion model Fro(L) = a*L + b starts from model_* (or model_file, tele-calibrate's
// motion_model.toml) and, with online, learns from every completed motion by recursive least
// squares.
struct SyncConfig {
  SyncMode mode = SyncMode::kPredictive;
  double model_a_s_per_mm = 0.022765;
  double model_b_s = 0.457812;
  std::string model_file;     // sets model_a_s_per_mm and model_b_s when not empty (path as given,
                              // relative to the working directory)
  bool online = true;         // update the model from completed motions
  double forgetting = 1.0;    // RLS forgetting factor (1: none)
  double deadband_mm = 1.0;   // the commanded target moves only when the hand moves this far
  int vr_motion_frames = 20;  // the VR arm's own animation length, in render frames (Tvr)
  double arm_state_hz = 100.0;          // slave -> master arm state reports
  double blocking_timeout_ms = 2000.0;  // busy this long past the predicted arrival: give up
  double misop_mm = 5.0;  // a command sent while the display is this far off is a mis-operation
  double observer_gain = 0.2;  // predictive: weight of each arm state's error in the correction
};

struct MasterConfig {
  double haptic_rate_hz = 1000.0;
  MasterDevice device = MasterDevice::kScripted;  // kPointer: mouse and keyboard, needs the window
  double position_scale = 3.0;
  std::array<double, 3> device_rpy_deg{0.0, 0.0, 0.0};  // device frame in the base frame
  bool map_orientation = true;
  double force_scale = 0.25;
  double max_force_N = 3.3;
  double max_force_rate_N_per_s = 2000.0;
  bool phase_align = true;        // align the haptic tick to the FT stream's arrival phase
  double phase_margin_us = 50.0;  // tick this long after the median arrival
  int command_divider = 1;        // send a command every N haptic ticks
};

struct SlaveConfig {
  double control_rate_hz = 1000.0;
  double clock_offset_ms = 0.0;          // simulated clock offset of the slave machine
  SlaveMode mode = SlaveMode::kPlanner;  // kServo: every command a setpoint (needs arm "mujoco")
  SlaveThreadingConfig threading;
};

struct ArmConfig {
  std::string model = "mujoco";  // "mujoco": physics (sim/mujoco_arm.hpp); "sim": kinematic
  std::string model_file;        // "mujoco": an MJCF file; empty: the embedded arm
  double motion_a_s_per_mm = 0.022765;
  double motion_b_s = 0.457812;
  double motion_noise_s = 0.005;            // sd of the per-motion duration noise (s)
  double servo_stiffness_N_per_m = 8000.0;  // "mujoco": the Cartesian impedance's translation
  double servo_damping_ratio = 0.9;
  // The mass the damping is tuned on: the embedded arm's apparent mass along z at the work pose.
  // The master's predictive display tracks the setpoints with it in servo mode.
  double servo_reference_mass_kg = 5.0;
  uint64_t seed = 1;
};

// The work cell's contact law (sim/contact_law.hpp): the tool tip, a sphere, against its boxes.
struct WorldConfig {
  double surface_stiffness_N_per_m = 3000.0;
  double surface_damping_Ns_per_m = 30.0;
  double friction = 0.3;  // Coulomb coefficient
  double tip_radius_m = 0.01;
  // A block (10x10 cm, this tall; 0: none) placed on the table under the tool this long into a
  // lockstep session (tele-lockstep, tele-stability): a surface the master's prior does not have.
  double block_height_m = 0.0;
  double block_appears_s = 3.0;
};

// The bilateral control architecture (docs/bilateral.md).
struct ControlConfig {
  ControlArchitecture architecture = ControlArchitecture::kDirect;
  // local_model: the master's prior of the surface's stiffness (its geometry is the VR work
  // cell's table), the stiffnesses it accepts from the slave's estimates (others are refused and
  // the master falls back to passivity-controlled direct feedback), and the time constant over
  // which it blends an estimate in.
  double model_prior_stiffness_N_per_m = 1000.0;
  double model_min_stiffness_N_per_m = 20.0;
  double model_max_stiffness_N_per_m = 20000.0;
  double model_blend_s = 0.1;
  // The most the blend may change the model's force on the tool per second (N/s, slave units):
  // an estimate that differs comes in without a step the operator feels.
  double model_force_rate_N_per_s = 10.0;
};

struct FtsConfig {
  std::string model = "sim";
  double rate_hz = 1000.0;
  double noise_N = 0.02;
  double noise_Nm = 0.002;
  std::array<double, 3> bias_N{0.0, 0.0, 0.0};
  std::array<double, 3> bias_Nm{0.0, 0.0, 0.0};
  int tare_samples = 200;  // averaged at start to remove the bias; 0: no tare
  uint64_t seed = 2;
};

struct OperatorConfig {
  uint64_t seed = 1;
  double press_depth_m = 0.004;
  double time_scale = 1.0;
  double tremor_m = 0.0002;
  bool repeat = true;
  bool wait_for_arm = true;          // leave a waypoint only once the displayed arm is there
  double arrive_tolerance_mm = 3.0;  // how close counts as there
  OperatorTask task = OperatorTask::kPickAndPlace;
  Grip grip = Grip::kFirm;
  // The grip's impedance (operator.hand.*); 0: the grip's preset.
  double hand_mass_kg = 0.0;
  double hand_damping_Ns_per_m = 0.0;
  double hand_stiffness_N_per_m = 0.0;
  double push_force_N = 0.5;  // intended push into the surface while pressing (stylus side)
  // A dynamic press: once pressing, the intended push swings by this fraction of push_force_N
  // about it, sinusoidally at push_hz (0: a steady push).
  double push_swing = 0.0;
  double push_hz = 1.0;
  // The simulated stylus (operator.stylus.*; Touch-class figures, docs/bilateral.md).
  double stylus_mass_kg = 0.045;
  double stylus_friction_N = 0.26;
};

struct LogConfig {
  std::string level = "info";
};

// Authenticated encryption of the link (net/secure_session.hpp).
struct SecurityConfig {
  // Holds master.key + slave.pub on the master, slave.key + master.pub on the slave (tele-keygen
  // writes all four). Relative paths are from the working directory.
  std::string key_dir;
  bool insecure = false;  // plain datagrams, no authentication: lab use only (--insecure)
};

struct Profile {
  ProfileInfo profile;
  LinkConfig link;
  NetConfig net;
  RealtimeSettings realtime;
  ThreadingConfig threading;
  VideoConfig video;
  MasterConfig master;
  SlaveConfig slave;
  ArmConfig arm;
  FtsConfig fts;
  WorldConfig world;
  ControlConfig control;
  OperatorConfig op;
  LogConfig log;
  SecurityConfig security;
  SweepConfig sweep;
  SyncConfig sync;
  SafetyConfig safety;
};

// The CPUs a process of `side` ("master", "slave" or "link") runs on: its own list when set;
// for the slave and the link, when the master is pinned (threading.cpus) and theirs is empty,
// every online CPU but the master's (unless that leaves none). Empty: any CPU.
std::vector<int> effectiveCpus(const Profile& p, const std::string& side);
// The haptic device frame's orientation in the robot base frame (master.device_rpy_deg).
Quat deviceInBase(const Profile& p);

// Loads a profile by name (compiled in) or path (contains '/' or ends in .toml), then applies
// `overrides` ("section.key=value"). Throws tele::ConfigError.
Profile loadProfile(const std::string& name_or_path,
                    const std::vector<std::string>& overrides = {});

// Parses profile text; `source` names it in errors.
Profile parseProfile(const std::string& toml_text, const std::string& source,
                     const std::vector<std::string>& overrides = {});

// Names of the compiled-in profiles.
std::vector<std::string> builtinProfileNames();
// Text of a compiled-in profile, or nullopt.
std::optional<std::string> builtinProfileText(const std::string& name);

// Every key of the schema with its current value, as TOML (sections and keys sorted).
std::string dumpProfile(const Profile& p);
// The same, as JSON ({"section": {"key": value}}), for result files.
nlohmann::json profileJson(const Profile& p);

}  // namespace tele
