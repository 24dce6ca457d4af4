#include "passivity.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "tele/core/counter.hpp"
#include "tele/core/metrics_json.hpp"

namespace tele::detail {

namespace {
constexpr double kDampingMinSpeed = 1e-3;  // m/s (device frame)
constexpr double kRestSpeed = 2e-4;        // m/s (device frame): below, the stylus is at rest
}  // namespace

uint32_t firstEpoch() noexcept {
  std::random_device rd;
  return (rd() & 0xFFFFu) << 16;
}

RemoteEnergy::Result RemoteEnergy::offer(uint32_t epoch, double in_J, double out_J,
                                         bool adopt_newer) noexcept {
  if (have_ && epoch == epoch_) {
    if (in_J < e_.in_J || out_J < e_.out_J) {
      bump(stale_);
      return Result::kStale;
    }
    e_ = {in_J, out_J};
    bump(accepted_);
    return Result::kAccepted;
  }
  const bool other_session = (epoch >> 16) != (epoch_ >> 16);
  const bool newer_anchor = static_cast<int16_t>(static_cast<uint16_t>(epoch - epoch_)) > 0;
  if (adopt_newer && (!have_ || other_session || newer_anchor)) {
    have_ = true;
    epoch_ = epoch;
    e_ = {in_J, out_J};
    bump(accepted_);
    return Result::kNewEpoch;
  }
  bump(other_epoch_);
  return Result::kOtherEpoch;
}

void RemoteEnergy::restart(uint32_t epoch) noexcept {
  have_ = true;
  epoch_ = epoch;
  e_ = {};
}

nlohmann::json RemoteEnergy::countsJson() const {
  return {{"accepted", accepted_.load()},
          {"stale", stale_.load()},
          {"other_epoch", other_epoch_.load()}};
}

MasterPassivity::MasterPassivity(const Params& params) noexcept
    : params_(params),
      to_slave_(params.position_scale / params.force_scale),
      alpha_v_(1.0 - std::exp(-2.0 * std::numbers::pi * params.velocity_hz * params.dt_s)) {}

void MasterPassivity::restart(uint32_t epoch, const Vec3& p_stylus) noexcept {
  started_ = true;
  resync_ = false;
  without_remote_ = 0;
  epoch_ = epoch;
  p_prev_ = p_stylus;
  v_.setZero();
  f_prev_.setZero();
  port_ = {};
  remote_.restart(epoch);
}

void MasterPassivity::remote(uint32_t epoch, double in_J, double out_J) noexcept {
  if (!started_) return;
  if (remote_.offer(epoch, in_J, out_J, /*adopt_newer=*/false) == RemoteEnergy::Result::kAccepted) {
    without_remote_ = 0;
  }
  remote_in_J_.store(remote_.inJ(), std::memory_order_relaxed);
}

// Real-time safe.
Vec3 MasterPassivity::tick(const Vec3& p_stylus, const Vec3& f, bool p_valid) noexcept {
  if (!started_) return f;
  if (remote_.inJ() == 0.0) ++without_remote_;
  if (!p_valid) {
    resync_ = true;
    f_prev_ = f;
    return f;
  }
  if (resync_) {
    resync_ = false;
    p_prev_ = p_stylus;
    v_.setZero();
  }
  const double dt = params_.dt_s;
  // The observer: the work of the force written last tick over the motion since (slave units).
  const Vec3 dp = p_stylus - p_prev_;
  p_prev_ = p_stylus;
  port_.add(f_prev_.dot(dp) * to_slave_);
  v_ += alpha_v_ * (dp / dt - v_);
  // The controller: what the operator may still be given, and what this force would give.
  const double budget = std::max(0.0, (local_budget_ ? port_.in_J : remote_.inJ()) - port_.out_J);
  const double predicted = f.dot(v_) * dt * to_slave_;
  Vec3 out = f;
  const double v2 = v_.squaredNorm();
  // At rest a force does no work: it passes (else a filtered velocity's decaying tail would cut
  // a held contact's whole force, the tail's direction being the force's). Whatever the stylus
  // then gives out creeping is observed all the same, and taken back once it moves.
  if (predicted > budget && v2 >= kRestSpeed * kRestSpeed) {
    // A damper along the predicted motion taking exactly the excess: (f - a v).v dt = budget;
    // or, bounded (local_model), as much of it as the bound takes this tick.
    double a = (predicted - budget) / (v2 * dt * to_slave_);
    if (local_budget_ && params_.max_damping_Ns_per_m > 0.0) {
      a = std::min(a, params_.max_damping_Ns_per_m);
    }
    out = f - a * v_;
    dissipated_J_.store(dissipated_J_.load(std::memory_order_relaxed) + a * v2 * dt * to_slave_,
                        std::memory_order_relaxed);
    bump(active_ticks_);
    // The damping is the PC's figure where the stylus moves; nearly at rest any force along the
    // (tiny) motion makes it arbitrarily large while the force it removes stays below |f|.
    if (v2 >= kDampingMinSpeed * kDampingMinSpeed) {
      damping_mNs_per_m_.record(static_cast<int64_t>(std::llround(a * 1e3)));
    }
  }
  f_prev_ = out;
  port_in_J_.store(port_.in_J, std::memory_order_relaxed);
  port_out_J_.store(port_.out_J, std::memory_order_relaxed);
  return out;
}

nlohmann::json MasterPassivity::json() const {
  return {{"port_J", {{"in", port_in_J_.load()}, {"out", port_out_J_.load()}}},
          {"remote_in_J", remote_in_J_.load()},
          {"dissipated_J", dissipated_J_.load()},
          {"active_ticks", active_ticks_.load()},
          {"damping_Ns_per_m", histogramJson(damping_mNs_per_m_.snapshot(), 1e3)},
          {"energy_msgs", remote_.countsJson()}};
}

SlavePassivity::SlavePassivity(const Params& params) noexcept : params_(params) {}

void SlavePassivity::remote(uint32_t epoch, double in_J, double out_J,
                            const Vec3& p_tool) noexcept {
  if (remote_.offer(epoch, in_J, out_J, /*adopt_newer=*/true) == RemoteEnergy::Result::kNewEpoch) {
    started_ = true;
    holding_ = false;
    p_prev_ = p_tool;
    f_env_.setZero();
    port_ = {};
  }
  remote_in_J_.store(remote_.inJ(), std::memory_order_relaxed);
}

// Real-time safe.
void SlavePassivity::observe(const Vec3& f_env, const Vec3& p_tool) noexcept {
  if (!started_) return;
  // The environment's force did f.dp on the tool over the tick, so the channel did -f.dp on it
  // (the force sensed at the tick's start, as the master's written force acts over its tick).
  // Below the contact threshold the sensor reads its noise and the tool's residual inertia, not a
  // contact: no work is counted (else the noise, rectified, would count as both in and out).
  if (f_env.norm() >= params_.contact_force_N) port_.add(-f_env.dot(p_tool - p_prev_));
  p_prev_ = p_tool;
  f_env_ = f_env;
  port_in_J_.store(port_.in_J, std::memory_order_relaxed);
  port_out_J_.store(port_.out_J, std::memory_order_relaxed);
}

// Real-time safe.
Vec3 SlavePassivity::setpoint(const Vec3& p_cmd, const Vec3& p_tool) noexcept {
  if (!started_) return p_cmd;
  // In contact from contact_force_N on, out below release_force_N: without the hysteresis a
  // hold-back that eases the tool off the surface would let go of it, and push again, each tick.
  const double fn = f_env_.norm();
  if (fn >= params_.contact_force_N) {
    holding_ = true;
    n_ = -f_env_ / fn;  // into the surface
  } else if (fn < params_.release_force_N) {
    holding_ = false;
  }
  if (!holding_) return p_cmd;
  // The servo's spring may hold no more push into the surface than the budget.
  const Vec3& n = n_;
  const double e = (p_cmd - p_tool).dot(n);
  const double budget = std::max(0.0, remote_.inJ() - port_.out_J);
  const double e_max = std::sqrt(2.0 * budget / params_.servo_stiffness_N_per_m);
  if (e <= e_max) return p_cmd;
  bump(held_ticks_);
  const double back_mm = (e - e_max) * 1e3;
  if (back_mm > hold_back_max_mm_.load(std::memory_order_relaxed)) {
    hold_back_max_mm_.store(back_mm, std::memory_order_relaxed);
  }
  return p_cmd - (e - e_max) * n;
}

nlohmann::json SlavePassivity::json() const {
  return {{"port_J", {{"in", port_in_J_.load()}, {"out", port_out_J_.load()}}},
          {"remote_in_J", remote_in_J_.load()},
          {"held_ticks", held_ticks_.load()},
          {"hold_back_max_mm", hold_back_max_mm_.load()},
          {"energy_msgs", remote_.countsJson()}};
}

}  // namespace tele::detail
