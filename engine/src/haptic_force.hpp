// The master's force path, on the haptic thread: the FT samples the receive thread hands over
// through a ring, the newest rendered through the force mapping (scale, frame, clamp, rate limit)
// to the device, a stale stream or a faulted device faded to zero within kFadeS. It owns the
// FT-delay histogram (sensing to the force written), the phase aligner, the force's safety counts
// and the live values a display reads.
//
//   HapticForce force(profile, device.maxForceN(), period_ns, ft_ring, clock, feed.haptic, rtlog);
//   const int64_t shift = force.tick(t, device_ok, device);   // haptic thread, every tick
//
// Threads: tick() on the haptic thread only (real-time safe); the receive thread pushes into the
// ring; the accessors and json() from any thread: they read atomics, histograms and a mailbox
// that tick() publishes.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "device_fault_watch.hpp"
#include "passivity.hpp"
#include "tele/config/profile.hpp"
#include "tele/core/force_mapping.hpp"
#include "tele/core/histogram.hpp"
#include "tele/drivers/haptic_device.hpp"
#include "tele/engine/display_feed.hpp"
#include "tele/engine/phase_aligner.hpp"
#include "tele/net/clock_sync.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/rt_log.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace tele::detail {

// One FT sample on its way from the receive thread to the haptic loop.
struct FtArrival {
  net::FtSampleMsg sample;
  int64_t arrival_ns = 0;  // master clock, when the kernel received the datagram
  // When the haptic loop could first take it: in multi mode when the receive thread handed it
  // over (its wake-up and decryption after the arrival), in single mode the arrival (the loop
  // reads the socket itself). The tick's phase is aligned to this.
  int64_t ready_ns = 0;
};

class HapticForce {
 public:
  // A stale FT stream's (or a faulted device's) force is zero within this long (s), whatever the
  // rate limit: 7 ms of fade leaves the tick that notices and the scheduler room within 10 ms.
  static constexpr double kFadeS = 0.007;
  // A run of force clamps (or rate limits) is logged once; it ends after this many ticks free of
  // them.
  static constexpr uint32_t kLogQuietTicks = 500;

  // `in` is the receive thread's hand-off, `clock` the clock-sync estimate (to translate sensing
  // times), `live` where the display reads this loop's values.
  HapticForce(const Profile& p, double device_max_N, int64_t period_ns, SpscRing<FtArrival>& in,
              const Mailbox<net::ClockEstimate>& clock, Mailbox<HapticLive>& live, RtLog& log);

  // One tick, after the command: takes every sample that arrived, renders the newest (or fades),
  // writes the force to `dev`, records the delays. `device_ok`: the device's read this tick
  // succeeded. Returns the aligner's phase shift for the later deadlines. Real-time safe.
  // `p_stylus`: the device's position this tick (device frame), for the passivity controller.
  int64_t tick(const TickInfo& t, bool device_ok, HapticDevice& dev,
               const Vec3& p_stylus = Vec3::Zero()) noexcept;
  // control.architecture = "tdpa": every force goes through `pc` before it is written (it must
  // outlive this). Before the haptic loop starts.
  void usePassivity(MasterPassivity* pc) noexcept { pc_ = pc; }
  // control.architecture = "local_model", before each tick: `on`, the next tick renders `f_base`
  // (the local model's force on the tool, base frame, slave units) instead of the newest FT
  // sample, through the same mapping; a stale FT stream does not fade it (the model is local).
  // A switch between the model's force and the measured one (the fallback, and back) goes at
  // control.model_force_rate_N_per_s (scaled to the device), as the model's own changes do.
  void renderLocal(bool on, const Vec3& f_base) noexcept {
    if (on != local_) switching_ = true;
    local_ = on;
    f_local_ = f_base;
  }

  // Any thread.
  [[nodiscard]] const Histogram& ftDelayNs() const noexcept { return ft_delay_ns_; }
  [[nodiscard]] Vec3 forceN() const noexcept;
  // The newest rendered sample's sensing time on the master's clock (0 before the first).
  [[nodiscard]] int64_t newestSensedNs() const noexcept { return newest_sensed_ns_.load(); }
  [[nodiscard]] uint64_t staleFades() const noexcept { return stale_fades_.load(); }
  // {"force": ..., "fade_ms": ..., "phase_align": ..., the ft_* counts, force_step_max_N}: the
  // metrics builder places them.
  [[nodiscard]] nlohmann::json json() const;

 private:
  // What the metrics read of the aligner and the mapping, published by tick().
  struct Published {
    uint64_t clamped = 0;
    uint64_t rate_limited = 0;
    uint64_t corrections = 0;
    uint64_t restarts = 0;
    int64_t total_shift_ns = 0;
    int64_t wait_p50_ns = 0;
    int64_t spread_ns = 0;
  };
  void logLimits(const Vec3& f, uint64_t clamps, uint64_t limited) noexcept;
  void publish(const Vec3& f) noexcept;

  const int64_t stale_ns_;
  const double max_rate_N_per_s_;
  const double switch_rate_N_per_s_;  // device frame
  const double dt_s_;
  SpscRing<FtArrival>& in_;
  const Mailbox<net::ClockEstimate>& clock_;
  Mailbox<HapticLive>& live_out_;
  RtLog& log_;
  DeviceFaultWatch write_faults_;
  MasterPassivity* pc_ = nullptr;
  bool local_ = false;
  bool switching_ = false;  // between the model's force and the measured: at switch_rate
  Vec3 f_local_ = Vec3::Zero();

  // The haptic thread's.
  ForceMapping fmap_;
  PhaseAligner aligner_;
  bool have_sample_ = false;
  FtArrival newest_;
  bool fading_ = false;             // a stale sample's force is fading out
  int64_t stale_at_ns_ = 0;         // when the newest sample went stale
  double fade_rate_N_per_s_ = 0.0;  // the fade's minimum rate (kFadeS from its start)
  bool device_fading_ = false;      // the haptic device reports a fault: its force fades out
  double device_fade_rate_N_per_s_ = 0.0;
  // Ticks since the force was last clamped, and rate-limited (saturating at kLogQuietTicks).
  uint32_t unclamped_ticks_ = kLogQuietTicks;
  uint32_t unlimited_ticks_ = kLogQuietTicks;
  Vec3 f_prev_ = Vec3::Zero();  // the force written at the previous tick
  HapticLive live_;

  // Written by the haptic thread, read by any.
  Histogram ft_delay_ns_;
  Histogram fade_ns_;  // stale to zero force written
  std::atomic<uint64_t> superseded_{0};
  std::atomic<uint64_t> delay_unrecorded_{0};
  std::atomic<uint64_t> unsynced_{0};
  std::atomic<uint64_t> stale_fades_{0};
  std::atomic<double> step_max_N_{0.0};  // largest tick-to-tick step outside fades
  std::atomic<int64_t> newest_sensed_ns_{0};
  std::array<std::atomic<double>, 3> force_N_{};
  std::atomic<double> peak_N_{0.0};
  Mailbox<Published> published_;
};

}  // namespace tele::detail
