#include "haptic_force.hpp"

#include "side_common.hpp"
#include "tele/core/metrics_json.hpp"

namespace tele::detail {

namespace {

ForceMappingParams forceParams(const Profile& p, double device_max_N) {
  return ForceMappingParams{p.master.force_scale, std::min(p.master.max_force_N, device_max_N),
                            p.master.max_force_rate_N_per_s, deviceInBase(p)};
}

}  // namespace

HapticForce::HapticForce(const Profile& p, double device_max_N, int64_t period_ns,
                         SpscRing<FtArrival>& in, const Mailbox<net::ClockEstimate>& clock,
                         Mailbox<HapticLive>& live, RtLog& log)
    : stale_ns_(msToNs(p.safety.ft_stale_ms)),
      max_rate_N_per_s_(p.master.max_force_rate_N_per_s),
      switch_rate_N_per_s_(p.control.model_force_rate_N_per_s * p.master.force_scale),
      dt_s_(static_cast<double>(period_ns) * 1e-9),
      in_(in),
      clock_(clock),
      live_out_(live),
      log_(log),
      write_faults_("haptic device force", "force not rendered", log),
      fmap_(forceParams(p, device_max_N)),
      aligner_(period_ns, static_cast<int64_t>(p.master.phase_margin_us * 1e3),
               p.master.phase_align) {
  published_.write(Published{});
}

int64_t HapticForce::tick(const TickInfo& t, bool device_ok, HapticDevice& dev,
                          const Vec3& p_stylus) noexcept {
  const int64_t now = t.wake_ns;
  // A faulted device's force fades out as a stale stream's does.
  if (!device_ok && !device_fading_) device_fade_rate_N_per_s_ = fmap_.last().norm() / kFadeS;
  device_fading_ = !device_ok;

  // Take every sample that arrived since the last tick; only the newest is rendered.
  bool fresh = false;
  FtArrival a;
  std::array<int64_t, 64> sensed_ns;  // of every sample taken, for the delay histogram
  size_t taken = 0;
  while (in_.tryPop(a)) {
    if (fresh) bump(superseded_);
    aligner_.taken(t.deadline_ns, a.ready_ns, a.sample.sensed_ns);
    newest_ = a;
    fresh = true;
    if (taken < sensed_ns.size()) {
      sensed_ns[taken++] = a.sample.sensed_ns;
    } else {
      bump(delay_unrecorded_);
    }
  }
  if (fresh) {
    have_sample_ = true;
    fading_ = false;
  }
  // A sample older than safety.ft_stale_ms is no longer the robot's state: fade it out, at the
  // rate limit or faster, so that the force is zero within kFadeS.
  if (have_sample_ && now - newest_.arrival_ns > stale_ns_ && !local_) {
    have_sample_ = false;
    fading_ = true;
    stale_at_ns_ = newest_.arrival_ns + stale_ns_;
    fade_rate_N_per_s_ = fmap_.last().norm() / kFadeS;
    bump(stale_fades_);
    if (!local_) {
      log_.warn("FT stream stale ({:.1f} ms since the newest sample): force fading out",
                nsToMs(now - newest_.arrival_ns));
    }
  }

  // Keep re-mapping the newest sample so the rate limit ramps towards it (also after a loss of
  // the link: the force comes back at the rate limit).
  const uint64_t clamps = fmap_.clampCount();
  const uint64_t limited = fmap_.rateLimitCount();
  const Vec3 f_mapped =
      device_fading_ ? fmap_.fadeToZero(dt_s_, device_fade_rate_N_per_s_)
      : local_       ? fmap_.map(Wrench{f_local_, Vec3::Zero()}, Quat::Identity(), dt_s_)
      : have_sample_ ? fmap_.map(newest_.sample.w_sensor, newest_.sample.R_base_sensor, dt_s_)
                     : fmap_.fadeToZero(dt_s_, fade_rate_N_per_s_);
  // Passivity control cuts the force's component along the stylus's motion; it never adds force.
  // What it released comes back at the rate limit, from the force last written (its cuts are
  // immediate: a slower cut would give out energy the budget does not have).
  Vec3 f = f_mapped;
  if (pc_ != nullptr) {
    if (max_rate_N_per_s_ > 0.0) f = stepToward(f_prev_, f_mapped, max_rate_N_per_s_ * dt_s_);
    if (switching_) {
      // The model/measured switch goes at its own, slower rate, until that no longer binds.
      const Vec3 slowed = stepToward(f_prev_, f, switch_rate_N_per_s_ * dt_s_);
      switching_ = slowed != f;
      f = slowed;
    }
    f = pc_->tick(p_stylus, f, device_ok);
  }
  write_faults_.check(dev.writeForce(f, now));
  const int64_t t_written = nowNs();
  // The fade's length, from the moment the sample went stale to the zero force written.
  if (fading_ && f.isZero()) {
    fading_ = false;
    fade_ns_.record(t_written - stale_at_ns_);
  }
  logLimits(f, clamps, limited);
  // The largest tick-to-tick step outside fades shows the rate limit held.
  if (have_sample_) {
    const double step = (f - f_prev_).norm();
    if (step > step_max_N_.load(std::memory_order_relaxed)) {
      step_max_N_.store(step, std::memory_order_relaxed);
    }
  }
  f_prev_ = f;

  // FT delay of every sample taken: sensing (slave clock, translated) to the moment the force of
  // it, or of a newer sample, was written. A sample that waited behind other work counts with its
  // whole wait even when a newer one superseded it.
  if (fresh) {
    net::ClockEstimate ce;
    live_.ft_delay_valid = clock_.read(ce) && ce.valid;
    if (live_.ft_delay_valid) {
      for (size_t i = 0; i < taken; ++i)
        ft_delay_ns_.record(t_written - (sensed_ns[i] - ce.offset_ns));
      newest_sensed_ns_.store(newest_.sample.sensed_ns - ce.offset_ns, std::memory_order_relaxed);
      live_.ft_delay_ms = nsToMs(t_written - (newest_.sample.sensed_ns - ce.offset_ns));
    } else {
      bump(unsynced_);
    }
    live_.ft_force_base_N = newest_.sample.R_base_sensor * newest_.sample.w_sensor.force_N;
    ++live_.samples;
  }
  // Every tick: the force rendered now, faded or not, for the display.
  live_.force_device_N = f;
  live_.written_ns = t_written;
  live_out_.write(live_);
  const int64_t shift = aligner_.onTick();
  publish(f);
  return shift;
}

// The safety limits on the force: the first tick of each run of clamps and of rate limits (a run
// ends after kLogQuietTicks without one) is logged; every tick is counted.
void HapticForce::logLimits(const Vec3& f, uint64_t clamps, uint64_t limited) noexcept {
  if (fmap_.clampCount() != clamps) {
    if (unclamped_ticks_ >= kLogQuietTicks) {
      log_.warn("force clamped to {:.2f} N (master.max_force_N or the device)", f.norm());
    }
    unclamped_ticks_ = 0;
  } else if (unclamped_ticks_ < kLogQuietTicks) {
    ++unclamped_ticks_;
  }
  if (fmap_.rateLimitCount() != limited && have_sample_) {
    if (unlimited_ticks_ >= kLogQuietTicks) {
      log_.info("force rate limited to {:.0f} N/s", max_rate_N_per_s_);
    }
    unlimited_ticks_ = 0;
  } else if (unlimited_ticks_ < kLogQuietTicks) {
    ++unlimited_ticks_;
  }
}

void HapticForce::publish(const Vec3& f) noexcept {
  for (int i = 0; i < 3; ++i)
    force_N_[static_cast<size_t>(i)].store(f[i], std::memory_order_relaxed);
  const double magnitude = f.norm();
  if (magnitude > peak_N_.load(std::memory_order_relaxed)) {
    peak_N_.store(magnitude, std::memory_order_relaxed);
  }
  // Every tick (a few stores): the metrics then read the counts as they are, from any thread.
  published_.write(Published{fmap_.clampCount(), fmap_.rateLimitCount(), aligner_.corrections(),
                             aligner_.restarts(), aligner_.totalShiftNs(), aligner_.lastWaitP50Ns(),
                             aligner_.spreadNs()});
}

Vec3 HapticForce::forceN() const noexcept {
  Vec3 f;
  for (int i = 0; i < 3; ++i)
    f[i] = force_N_[static_cast<size_t>(i)].load(std::memory_order_relaxed);
  return f;
}

nlohmann::json HapticForce::json() const {
  Published pub;
  (void)published_.read(pub);
  const Vec3 f = forceN();
  return {{"force",
           {{"last_N", {f[0], f[1], f[2]}},
            {"peak_N", peak_N_.load()},
            {"clamped", pub.clamped},
            {"rate_limited", pub.rate_limited}}},
          {"fade_ms", histogramJson(fade_ns_.snapshot(), 1e6)},
          {"force_step_max_N", step_max_N_.load()},
          {"ft_samples_superseded", superseded_.load()},
          {"ft_delay_unrecorded", delay_unrecorded_.load()},
          {"ft_samples_unsynced", unsynced_.load()},
          {"ft_stale_fades", stale_fades_.load()},
          {"device_write", write_faults_.json()},
          {"phase_align",
           {{"enabled", aligner_.enabled()},
            {"corrections", pub.corrections},
            {"total_shift_us", nsToUs(pub.total_shift_ns)},
            {"wait_p50_us", nsToUs(pub.wait_p50_ns)},
            {"delay_spread_us", nsToUs(pub.spread_ns)},
            {"restarts", pub.restarts}}}};
}

}  // namespace tele::detail
