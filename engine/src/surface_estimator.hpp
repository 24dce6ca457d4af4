// The slave's estimate of the surface the tool touches (control.architecture = "local_model",
// docs/local-model.md), from the FT samples and the tool's positions only: a plane n.x = h and the
// contact law f = k d + b d' along n, d = n.(q - x) the depth of the tool's centre x past the
// plane through q (a point near the contact: a normal that wavers does not move the plane there).
//
//   - The normal is the measured force's direction while in contact (low-pass filtered).
//   - The plane is through the point p0 where the force first rose past contact_force_N (each
//     contact episode anew), corrected by recursive least squares: f = k d0 + b d0' + c over the
//     depth d0 = n.(p0 - x) past that point, so that q = p0 + (c / k) n. The RLS forgets (lambda
//     per sample) and its covariance is bounded (a steady press excites only one direction; the
//     others must not wind up).
//   - Free of contact, the tool's centre is where no surface is: a plane above it is lowered to it
//     (a surface that went away, or a prior that was too high).
//
//   SurfaceEstimator est(params);
//   est.observe(f_env_base, p_tool_base, sensed_ns);   // every FT sample, control thread
//   if (est.due(now)) link.send(est.message());
//
// Threads: one owner (the slave's control thread); json() from any thread. Real-time safe.
#pragma once

#include <Eigen/Core>
#include <array>
#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "tele/core/types.hpp"
#include "tele/net/wire.hpp"

namespace tele::detail {

class SurfaceEstimator {
 public:
  struct Params {
    double contact_force_N = 0.2;               // a contact from this force along the normal on
    double release_force_N = 0.05;              // and until it falls below this
    double initial_stiffness_N_per_m = 1000.0;  // the RLS's start (its covariance is wide)
    double forgetting = 0.999;                  // per sample: a memory of about 1 s at 1 kHz
    double normal_hz = 5.0;                     // the normal's filter
    double velocity_hz = 50.0;                  // the depth rate's filter
    double vacate_margin_m = 0.001;  // free of contact this far past the plane: it is lower
  };
  explicit SurfaceEstimator(const Params& params) noexcept;

  // One FT sample: the environment's force on the tool (base frame, tared) and the tool's centre.
  void observe(const Vec3& f_env, const Vec3& p_tool, int64_t sensed_ns) noexcept;
  // Whether an update is due at `now` (10 ms after the last while the estimate moves, 100 ms
  // otherwise); message() marks it sent.
  [[nodiscard]] bool due(int64_t now) const noexcept;
  net::ModelUpdateMsg message(int64_t now) noexcept;

  [[nodiscard]] bool inContact() const noexcept { return contact_; }
  [[nodiscard]] const Vec3& normal() const noexcept { return n_; }
  [[nodiscard]] Vec3 point() const noexcept;
  [[nodiscard]] double stiffness() const noexcept { return theta_[0]; }
  [[nodiscard]] double damping() const noexcept { return std::max(0.0, theta_[1]); }
  [[nodiscard]] double confidence() const noexcept;
  // Any thread.
  [[nodiscard]] nlohmann::json json() const;

  static constexpr int64_t kFastNs = 10'000'000;
  static constexpr int64_t kSlowNs = 100'000'000;

 private:
  void startEpisode(const Vec3& f_env, const Vec3& p_tool) noexcept;
  void update(double d0, double d0_rate, double f_n) noexcept;
  void boundCovariance() noexcept;

  Params params_;
  double alpha_n_ = 0.0, alpha_v_ = 0.0;  // the filters' coefficients per sample
  double dt_s_ = 0.001;                   // from the samples' times
  bool touched_ = false;                  // a contact was ever seen
  bool contact_ = false;
  bool have_prev_ = false;
  int64_t prev_ns_ = 0;
  Vec3 p_prev_ = Vec3::Zero();
  Vec3 n_ = Vec3::UnitZ();
  Vec3 p0_ = Vec3::Zero();       // where the episode's force appeared (tool centre)
  Vec3 vacated_ = Vec3::Zero();  // free-motion bound on the plane, before a touch
  bool have_vacated_ = false;
  double d_rate_ = 0.0;    // filtered depth rate
  Eigen::Vector3d theta_;  // k, b, c
  Eigen::Matrix3d P_;
  double residual_var_ = 0.0;  // of the force fit (N^2), forgetting as theta
  double force_n_ = 0.0;
  int64_t sensed_ns_ = 0;
  uint32_t seq_ = 0;
  bool moved_ = true;  // the estimate changed since the last message
  int64_t sent_ns_ = INT64_MIN / 2;
  std::atomic<uint32_t> episodes_{0};
  std::atomic<uint64_t> samples_{0};
  std::atomic<uint64_t> vacated_count_{0};
  std::atomic<uint64_t> rejected_{0};  // non-finite readings
  std::atomic<uint64_t> messages_{0};
  std::atomic<double> k_pub_{0.0}, b_pub_{0.0}, conf_pub_{0.0};
  std::array<std::atomic<double>, 3> n_pub_{}, q_pub_{}, f_pub_{};
};

}  // namespace tele::detail
