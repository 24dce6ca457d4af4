// The master engine's wiring: its components, the threads that run them and the hand-offs between
// them. master_engine.cpp starts, ticks and stops it; master_metrics.cpp reads it for status()
// and metrics(), through the components' any-thread accessors only.
//
//   haptic thread (or the host's, tick()):  device read → AnchoredMapping → CommandGate → link
//                                          send; ft ring → HapticForce → device force
//   network-receive thread (io):            MasterLink: datagrams, pings, heartbeats, e-stop
//   video receive, decode, render threads:  MasterVideo, VrSync's display side
//   single mode: one thread runs all of them in turn (cycle()).
#pragma once

#include <asio/io_context.hpp>
#include <memory>
#include <thread>
#include <vector>

#include "anchored_mapping.hpp"
#include "haptic_force.hpp"
#include "link_security.hpp"
#include "local_model.hpp"
#include "master_link.hpp"
#include "master_video.hpp"
#include "passivity.hpp"
#include "side_common.hpp"
#include "tele/engine/command_gate.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/vr_sync.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/realtime.hpp"
#include "tele/threads/rt_log.hpp"

namespace tele {

struct MasterEngine::Impl {
  Impl(const Profile& profile, HapticDevice& device);

  // One haptic cycle, from the haptic thread or the host's (tick()). Real-time safe but for
  // single mode's receive, decode and render steps.
  int64_t cycle(const TickInfo& t) noexcept;
  // The render stage: the VR arm's displayed pose for this frame, then the video composition.
  // Real-time safe.
  void renderTick() noexcept;

  Profile p;
  HapticDevice& dev;
  const int64_t period_ns;
  const bool single;
  const uint64_t render_every;  // single mode: render every this many haptic ticks
  RtLog rtlog;
  RtLogDrain drain;

  // Hand-offs between the threads; what a display reads (poses, frames, live values) in feed.
  DisplayFeed feed;
  Mailbox<net::ClockEstimate> clock;          // receive thread → everyone
  SpscRing<detail::FtArrival> ft_ring{1024};  // receive thread → haptic thread
  Mailbox<net::EnergyMsg> slave_energy;       // receive thread → haptic thread (tdpa)
  Mailbox<net::ModelUpdateMsg> slave_model;   // receive thread → haptic thread (local_model)

  // The VR arm's synchronisation: the gate in the haptic thread, the display in the render stage,
  // the slave's reports from the receive thread (VrSync's rings).
  CommandGate gate;
  VrSync vr;

  // The network-receive thread's (single mode: the one thread's).
  asio::io_context io;
  net::Transport* transport = &net::udpTransport();
  detail::LinkSecurity security;
  detail::MasterLink link;

  // The haptic thread's: stylus to command (the mapping, the sync mode's gate) and FT to force.
  detail::AnchoredMapping anchor;
  detail::HapticForce force;
  // control.architecture = "tdpa" (and "local_model", whose model it keeps passive): the master
  // port's passivity observer and controller.
  std::unique_ptr<detail::MasterPassivity> passivity;
  // control.architecture = "local_model": the surface the force is rendered from.
  std::unique_ptr<detail::LocalModel> local_model;
  uint64_t model_version = 0;  // of slave_model, the newest taken
  uint32_t energy_epoch = detail::firstEpoch();
  uint32_t energy_seq = 0;
  uint64_t energy_version = 0;  // of slave_energy, the newest taken
  bool energy_silence_logged = false;
  static constexpr uint64_t kEnergySilenceTicks = 3000;
  // local_model: the passivity controller's damper bound (device frame), repaying the energy the
  // model's updates gave out (docs/local-model.md).
  static constexpr double kModelDebtDamping_Ns_per_m = 10.0;
  detail::DeviceFaultWatch read_faults{"haptic device read", "force faded out, no commands", rtlog};
  uint32_t command_seq = 0;
  uint64_t command_fail_logged = 0;
  std::atomic<uint64_t> commands_sent{0};
  std::atomic<uint64_t> commands_gated{0};
  std::atomic<uint64_t> commands_refused{0};
  std::atomic<uint64_t> gate_timeouts{0};
  std::atomic<uint64_t> host_ticks{0};  // written by the host's thread, when host-driven

  // Video path (video.enabled): in multi mode on its own receive, decode and render threads.
  // video_io first: the video stage's socket and timer must go before their io_context.
  asio::io_context video_io;
  std::unique_ptr<detail::MasterVideo> video;
  std::atomic<uint32_t> camera_control_id{0};

  // Threads and the process's real-time set-up (start() and stop() only).
  std::thread net_thread;
  std::thread video_thread;
  std::thread decode_thread;
  std::unique_ptr<PeriodicThread> render;
  std::unique_ptr<PeriodicThread> haptic;  // null when host-driven
  bool host_driven = false;
  detail::ProcessHold hold;
  bool started = false;
  int64_t t_start_ns = 0;
  int64_t t_stop_ns = 0;

  // status()'s window (the caller's thread).
  HistogramSnapshot status_snap;
  HistogramSnapshot status_video_snap;

 private:
  int64_t singleTick(const TickInfo& t) noexcept;
  int64_t hapticTick(const TickInfo& t) noexcept;
  void commandTick(const Pose& target, uint32_t buttons, int64_t now) noexcept;
};

}  // namespace tele
