#include "local_model.hpp"

#include <cmath>

#include "side_common.hpp"
#include "tele/core/metrics_json.hpp"

namespace tele::detail {

namespace {

// An estimate whose plane is this far from the last event's starts another convergence event
// (a surface that moved or appeared).
constexpr double kMovedM = 0.002;
// Converged: the rendered stiffness within this fraction of the target's, the plane within
// kConvergedPlaneM, the target's confidence at least kConvergedConfidence.
constexpr double kConvergedTolerance = 0.2;
constexpr double kConvergedPlaneM = 0.001;
constexpr double kConvergedConfidence = 0.8;
constexpr double kDepthRateHz = 50.0;
// The most damping an estimate may have (N*s/m): far above a real surface's, far below what
// would make the rendered damper active at the haptic rate.
constexpr double kMaxDampingNs_per_m = 300.0;

}  // namespace

LocalModel::LocalModel(const Profile& p) noexcept
    : k_min_(p.control.model_min_stiffness_N_per_m),
      k_max_(p.control.model_max_stiffness_N_per_m),
      alpha_(1.0 - std::exp(-1.0 / (p.master.haptic_rate_hz * p.control.model_blend_s))),
      dt_s_(1.0 / p.master.haptic_rate_hz),
      rate_alpha_(1.0 - std::exp(-2.0 * std::numbers::pi * kDepthRateHz * dt_s_)),
      max_blend_step_N_(p.control.model_force_rate_N_per_s / p.master.haptic_rate_hz) {
  // The prior: the VR work cell's table, whose top is the base plane z = 0 (WorkCell::standard),
  // met by the tool's centre a tip radius above it, at the prior stiffness.
  rendered_.n = Vec3::UnitZ();
  rendered_.q = Vec3(0.0, 0.0, p.world.tip_radius_m);
  rendered_.k = p.control.model_prior_stiffness_N_per_m;
  target_ = rendered_;
  shown_.write({rendered_.n, rendered_.q, rendered_.k, 0.0, false});
}

LocalModel::Offer LocalModel::offer(const net::ModelUpdateMsg& m, int64_t now) noexcept {
  if (!order_.admit(m.estimate_seq)) {
    bump(stale_);
    return Offer::kStale;
  }
  if (m.touched && (!(m.stiffness_N_per_m >= k_min_ && m.stiffness_N_per_m <= k_max_) ||
                    m.damping_Ns_per_m > kMaxDampingNs_per_m)) {
    bump(refused_);
    fallback_ = true;
    return Offer::kRefused;
  }
  fallback_ = false;
  bump(accepted_);
  if (!m.touched) {
    // Not touched yet: only where no surface is (the tool went there freely) bounds the prior.
    if (m.normal.dot(target_.n) > 0.999 && target_.n.dot(m.point - target_.q) < 0.0) {
      target_.q = m.point;
    }
    return Offer::kAccepted;
  }
  target_ = {m.normal, m.point, m.stiffness_N_per_m, m.damping_Ns_per_m};
  confidence_ = m.confidence;
  if (m.in_contact && !in_event_ &&
      (!touched_ || std::abs(m.normal.dot(m.point - event_q_)) > kMovedM)) {
    in_event_ = true;
    touched_ = true;
    event_ns_ = now;
    event_q_ = m.point;
    events_.store(events_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  return Offer::kAccepted;
}

// Real-time safe.
Vec3 LocalModel::force(const Vec3& p_cmd, bool anchored, int64_t now) noexcept {
  // The blend: every parameter a first-order step towards the target, shortened so that the
  // force it changes at the tool's depth stays within the rate bound (the spring part; the
  // damping's follows the motion).
  Law next = blended(alpha_);
  if (anchored) {
    const double f_now = rendered_.k * std::max(0.0, depthOf(rendered_, p_cmd));
    const double f_next = next.k * std::max(0.0, depthOf(next, p_cmd));
    const double change = std::abs(f_next - f_now);
    if (change > max_blend_step_N_) {
      next = blended(alpha_ * max_blend_step_N_ / change);
      bump(rate_limited_ticks_);
    }
  }
  rendered_ = next;
  if (in_event_) converging(now);
  if (fallback_) bump(fallback_ticks_);
  shown_.write({rendered_.n, rendered_.q, rendered_.k, confidence_, fallback_});
  if (!anchored) {
    have_rate_ = false;
    return Vec3::Zero();
  }
  const double depth = rendered_.n.dot(rendered_.q - p_cmd);
  if (have_rate_) {
    depth_rate_ += rate_alpha_ * ((depth - depth_prev_) / dt_s_ - depth_rate_);
  } else {
    depth_rate_ = 0.0;
  }
  have_rate_ = true;
  depth_prev_ = depth;
  if (depth <= 0.0) return Vec3::Zero();
  bump(contact_ticks_);
  if (depth * 1e3 > depth_max_mm_.load(std::memory_order_relaxed)) {
    depth_max_mm_.store(depth * 1e3, std::memory_order_relaxed);
  }
  // A contact pushes, never pulls: the damping's share cannot make the force negative.
  return std::max(0.0, rendered_.k * depth + rendered_.b * depth_rate_) * rendered_.n;
}

LocalModel::Law LocalModel::blended(double a) const noexcept {
  Law l;
  l.k = rendered_.k + a * (target_.k - rendered_.k);
  l.b = rendered_.b + a * (target_.b - rendered_.b);
  l.q = rendered_.q + a * (target_.q - rendered_.q);
  l.n = (rendered_.n + a * (target_.n - rendered_.n)).normalized();
  return l;
}

void LocalModel::converging(int64_t now) noexcept {
  const bool close = std::abs(rendered_.k - target_.k) <= kConvergedTolerance * target_.k &&
                     std::abs(target_.n.dot(rendered_.q - target_.q)) <= kConvergedPlaneM &&
                     confidence_ >= kConvergedConfidence;
  if (!close) return;
  in_event_ = false;
  const double ms = nsToMs(now - event_ns_);
  if (first_convergence_ms_.load(std::memory_order_relaxed) < 0.0) {
    first_convergence_ms_.store(ms, std::memory_order_relaxed);
  }
  last_convergence_ms_.store(ms, std::memory_order_relaxed);
}

ShownSurface LocalModel::shown() const noexcept {
  ShownSurface s;
  (void)shown_.read(s);
  return s;
}

nlohmann::json LocalModel::json() const {
  const ShownSurface s = shown();
  return {
      {"rendered",
       {{"normal", {s.normal.x(), s.normal.y(), s.normal.z()}},
        {"point_mm", {s.point.x() * 1e3, s.point.y() * 1e3, s.point.z() * 1e3}},
        {"stiffness_N_per_m", s.stiffness_N_per_m},
        {"confidence", s.confidence}}},
      {"fallback", s.fallback},
      {"estimates",
       {{"accepted", accepted_.load()}, {"stale", stale_.load()}, {"refused", refused_.load()}}},
      {"fallback_ticks", fallback_ticks_.load()},
      {"contact_ticks", contact_ticks_.load()},
      {"blend_rate_limited_ticks", rate_limited_ticks_.load()},
      {"depth_max_mm", depth_max_mm_.load()},
      {"convergence_events", events_.load()},
      {"first_convergence_ms", first_convergence_ms_.load()},
      {"last_convergence_ms", last_convergence_ms_.load()}};
}

}  // namespace tele::detail
