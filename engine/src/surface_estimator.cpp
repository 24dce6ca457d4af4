#include "surface_estimator.hpp"

#include <cmath>
#include <numbers>

#include "side_common.hpp"

namespace tele::detail {

namespace {

// The RLS's starting covariance: the parameters' prior variances (k in N/m, b in N*s/m, c in N),
// for a fit whose residual is taken as 1 N (the confidence scales it by the residual measured).
// They also bound the covariance from above.
const Eigen::Vector3d kP0{5000.0 * 5000.0, 100.0 * 100.0, 1.0};
constexpr double kEpisodeWidening = 100.0;
constexpr double kGapS = 0.1;  // samples further apart than this: a gap, no rate across it
constexpr double kMinResidualVar = 1e-4;  // (0.01 N)^2: below any sensor's noise

double lowpassAlpha(double hz, double dt) {
  return 1.0 - std::exp(-2.0 * std::numbers::pi * hz * dt);
}

}  // namespace

SurfaceEstimator::SurfaceEstimator(const Params& params) noexcept : params_(params) {
  theta_ << params.initial_stiffness_N_per_m, 0.0, 0.0;
  P_ = kP0.asDiagonal();
  alpha_n_ = lowpassAlpha(params.normal_hz, dt_s_);
  alpha_v_ = lowpassAlpha(params.velocity_hz, dt_s_);
}

Vec3 SurfaceEstimator::point() const noexcept {
  return touched_ ? Vec3(p0_ + (theta_[2] / std::max(theta_[0], 1.0)) * n_) : vacated_;
}

double SurfaceEstimator::confidence() const noexcept {
  if (!touched_) return 0.0;
  const double sigma_k = std::sqrt(std::max(residual_var_, kMinResidualVar) * P_(0, 0));
  return std::clamp(1.0 - sigma_k / std::max(theta_[0], 1.0), 0.0, 1.0);
}

// Real-time safe.
void SurfaceEstimator::observe(const Vec3& f_env, const Vec3& p_tool, int64_t sensed_ns) noexcept {
  // A reading that is not a number is no measurement.
  if (!f_env.allFinite() || !p_tool.allFinite()) {
    bump(rejected_);
    return;
  }
  bool gap = !have_prev_;
  if (have_prev_ && sensed_ns > prev_ns_) {
    const double dt = nsToS(sensed_ns - prev_ns_);
    gap = dt >= kGapS;
    if (!gap && std::abs(dt - dt_s_) > 1e-6) {
      dt_s_ = dt;
      alpha_n_ = lowpassAlpha(params_.normal_hz, dt);
      alpha_v_ = lowpassAlpha(params_.velocity_hz, dt);
    }
    // After a gap the motion over it is no rate: the rate starts again.
    d_rate_ = gap ? 0.0 : d_rate_ + alpha_v_ * (-n_.dot(p_tool - p_prev_) / dt_s_ - d_rate_);
  }
  have_prev_ = true;
  prev_ns_ = sensed_ns;
  p_prev_ = p_tool;
  sensed_ns_ = sensed_ns;

  const double f = f_env.norm();
  if (!contact_ && f >= params_.contact_force_N) startEpisode(f_env, p_tool);
  if (contact_) {
    force_n_ = std::max(0.0, f_env.dot(n_));
    if (force_n_ < params_.release_force_N) {
      contact_ = false;
      force_n_ = 0.0;
    }
  }
  if (contact_) {
    // The normal from the force's direction, where the force stands clear of the sensor's noise.
    if (f >= params_.contact_force_N) {
      n_ += alpha_n_ * (f_env / f - n_);
      n_.normalize();
    }
    if (!gap) update(n_.dot(p0_ - p_tool), d_rate_, force_n_);
    bump(samples_);
    moved_ = true;
  } else if ((touched_ || have_vacated_) && n_.dot(point() - p_tool) > params_.vacate_margin_m) {
    // Free of contact past the plane: no surface is there. The plane goes down to the tool.
    if (touched_) {
      p0_ = p_tool;
      theta_[2] = 0.0;
    } else {
      vacated_ = p_tool;
    }
    bump(vacated_count_);
    moved_ = true;
  } else if (!touched_ && !have_vacated_) {
    // Before any touch: the lowest the tool went freely bounds where the surface can be.
    have_vacated_ = true;
    vacated_ = p_tool;
    moved_ = true;
  }
  k_pub_.store(stiffness(), std::memory_order_relaxed);
  b_pub_.store(damping(), std::memory_order_relaxed);
  conf_pub_.store(confidence(), std::memory_order_relaxed);
  for (size_t i = 0; i < 3; ++i) {
    n_pub_[i].store(n_[static_cast<int>(i)], std::memory_order_relaxed);
    q_pub_[i].store(point()[static_cast<int>(i)], std::memory_order_relaxed);
    f_pub_[i].store(f_env[static_cast<int>(i)], std::memory_order_relaxed);
  }
}

void SurfaceEstimator::startEpisode(const Vec3& f_env, const Vec3& p_tool) noexcept {
  contact_ = true;
  touched_ = true;
  n_ = f_env.normalized();
  // The plane through the tool's centre where the force appeared; the fit's c moves it.
  p0_ = p_tool;
  theta_[2] = 0.0;
  // Another contact may be another surface: the law's covariance widened (bounded by the
  // prior's), the plane's correction started afresh.
  P_.topLeftCorner<2, 2>() *= kEpisodeWidening;
  P_(2, 2) = kP0[2];
  P_.row(2).head<2>().setZero();
  P_.col(2).head<2>().setZero();
  boundCovariance();
  episodes_.store(episodes_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
}

// One step of recursive least squares with forgetting on f = k d + b d' + c.
void SurfaceEstimator::update(double d0, double d0_rate, double f_n) noexcept {
  const Eigen::Vector3d phi{d0, d0_rate, 1.0};
  const double lambda = params_.forgetting;
  const double err = f_n - phi.dot(theta_);
  const Eigen::Vector3d Pphi = P_ * phi;
  const double denom = lambda + phi.dot(Pphi);
  const Eigen::Vector3d K = Pphi / denom;
  theta_ += K * err;
  P_ = (P_ - K * Pphi.transpose()) / lambda;
  P_ = 0.5 * (P_ + P_.transpose());
  boundCovariance();
  theta_[0] = std::clamp(theta_[0], 1.0, net::kMaxModelStiffness_N_per_m);
  theta_[1] =
      std::clamp(theta_[1], -net::kMaxModelDamping_Ns_per_m, net::kMaxModelDamping_Ns_per_m);
  residual_var_ = lambda * residual_var_ + (1.0 - lambda) * err * err;
}

// A direction the motion does not excite keeps its prior's width, no wider.
void SurfaceEstimator::boundCovariance() noexcept {
  for (int i = 0; i < 3; ++i) {
    if (P_(i, i) > kP0[i]) {
      const double s = std::sqrt(kP0[i] / P_(i, i));
      P_.row(i) *= s;
      P_.col(i) *= s;
    }
  }
}

bool SurfaceEstimator::due(int64_t now) const noexcept {
  const int64_t since = now - sent_ns_;
  return since >= kSlowNs || (moved_ && since >= kFastNs);
}

net::ModelUpdateMsg SurfaceEstimator::message(int64_t now) noexcept {
  sent_ns_ = now;
  moved_ = false;
  bump(messages_);
  net::ModelUpdateMsg m;
  m.estimate_seq = ++seq_;
  m.episodes = episodes_.load(std::memory_order_relaxed);
  m.in_contact = contact_;
  m.touched = touched_;
  m.normal = n_;
  m.point = point();
  if (m.point.norm() > net::kMaxModelOffset_m) m.point *= net::kMaxModelOffset_m / m.point.norm();
  m.stiffness_N_per_m = stiffness();
  m.damping_Ns_per_m = damping();
  m.confidence = confidence();
  m.force_N = force_n_;
  m.sensed_ns = sensed_ns_;
  return m;
}

nlohmann::json SurfaceEstimator::json() const {
  return {{"normal", {n_pub_[0].load(), n_pub_[1].load(), n_pub_[2].load()}},
          {"force_N", {f_pub_[0].load(), f_pub_[1].load(), f_pub_[2].load()}},
          {"stiffness_N_per_m", k_pub_.load()},
          {"damping_Ns_per_m", b_pub_.load()},
          {"point_mm", {q_pub_[0].load() * 1e3, q_pub_[1].load() * 1e3, q_pub_[2].load() * 1e3}},
          {"confidence", conf_pub_.load()},
          {"episodes", episodes_.load()},
          {"contact_samples", samples_.load()},
          {"vacated", vacated_count_.load()},
          {"samples_rejected", rejected_.load()},
          {"updates_sent", messages_.load()}};
}

}  // namespace tele::detail
