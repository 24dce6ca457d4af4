// The arm's motion-time model of the paper (its section 3.4): Fro(L) = a·L + b, the time in
// seconds the real arm takes to reach a target L mm away, with the fits that produce it.
//
// tele-calibrate fits a and b once by ordinary least squares over measured motions
// (fitMotionModel); the master refines them online from every completed motion by recursive
// least squares (MotionModelRls), and holds its VR arm back by the regulation time
// t = Tro + Ttr - Tvr (regulationTime).
//
//   tele::LinearFit fit = tele::fitMotionModel(L_mm, T_s);      // set-up, may throw
//   auto rls = tele::MotionModelRls::fromGuess(fit.model);
//   rls.update(L_mm, T_s);                                      // real-time safe
//   double Tro_s = rls.model().timeS(L_mm);
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace tele {

// Fro(L) = a*L + b: motion time (s) of the arm for a hand distance L (mm). The defaults are the
// paper's fit.
struct MotionModel {
  double a_s_per_mm = 0.022765;
  double b_s = 0.457812;
  // Predicted motion time (s) for a distance of L_mm. Real-time safe.
  [[nodiscard]] double timeS(double L_mm) const noexcept { return a_s_per_mm * L_mm + b_s; }
};

// Ordinary least squares fit of T = a*L + b with the textbook standard errors
// (residual variance s^2 = SSR/(n-2); se_a = s/sqrt(Sxx); se_b = s*sqrt(1/n + mean(L)^2/Sxx)) and
// R^2 (1 when every T is equal, since the fit is then exact).
struct LinearFit {
  MotionModel model;
  double a_se = 0, b_se = 0;  // standard errors (s/mm, s)
  double r2 = 0;              // coefficient of determination
  double residual_s = 0;      // s, residual standard deviation (s)
  size_t n = 0;               // samples fitted
};

// Fits T_s (s) against L_mm (mm). Throws tele::Error when n < 3, the sizes differ, any value is
// non-finite, or all L are equal. Not real-time.
LinearFit fitMotionModel(std::span<const double> L_mm, std::span<const double> T_s);

// Two-parameter recursive least squares on (L, T) with a forgetting factor lambda in (0, 1]
// (1: no forgetting; a sample k updates old has weight lambda^k). It starts from an initial model
// and an initial covariance diag(p_a, p_b) in units of the timing noise variance: the prior
// weighs as much as 1/p_a (for a) and 1/p_b (for b) samples would, so a large P means a weak
// prior. At lambda = 1 with a large P the estimate equals the batch fit of the same samples.
// With lambda < 1 the covariance is not inflated beyond its initial trace, so that directions the
// motions do not excite (all of one length, say) cannot wind up.
class MotionModelRls {
 public:
  // Throws tele::Error when p_a or p_b is not finite and positive or lambda is not in (0, 1].
  MotionModelRls(MotionModel initial, double p_a, double p_b, double lambda = 1.0);

  // A prior around `guess` that the first few motions override even when the guess is off by a
  // factor of two: a prior standard deviation of kGuessSdA (0.01 s/mm) on a and kGuessSdB (0.5 s)
  // on b, each against an assumed timing noise of kGuessNoiseS (10 ms), that is
  // p_a = (0.01 / 0.01)^2 = 1 and p_b = (0.5 / 0.01)^2 = 2500.
  static MotionModelRls fromGuess(MotionModel guess, double lambda = 1.0);
  static constexpr double kGuessSdA = 0.01;
  static constexpr double kGuessSdB = 0.5;
  static constexpr double kGuessNoiseS = 0.01;

  // One completed motion of L_mm (mm) that took T_s (s). Non-finite or negative input is ignored
  // and counted. Real-time safe.
  void update(double L_mm, double T_s) noexcept;

  // The current estimate. Real-time safe.
  [[nodiscard]] const MotionModel& model() const noexcept { return model_; }
  // Samples used, and samples ignored as non-finite or negative. Real-time safe.
  [[nodiscard]] uint64_t updates() const noexcept { return updates_; }
  [[nodiscard]] uint64_t ignored() const noexcept { return ignored_; }
  // Standard deviations of a (s/mm) and b (s) from the covariance, scaled by the running
  // residual variance estimate (the minimised weighted cost over its degrees of freedom, the
  // effective sample count minus 2). NaN until there are more than 2 effective samples.
  // Real-time safe.
  [[nodiscard]] double aSd() const noexcept;
  [[nodiscard]] double bSd() const noexcept;
  // The running residual variance estimate (s^2); NaN while it has no degree of freedom.
  // Real-time safe.
  [[nodiscard]] double residualVariance() const noexcept;

 private:
  MotionModel model_;
  // Symmetric covariance [[p_aa, p_ab], [p_ab, p_bb]] in units of the noise variance.
  double p_aa_, p_ab_ = 0.0, p_bb_;
  double p_trace_max_;  // with forgetting, P is not inflated past its initial trace
  double lambda_;
  double cost_ = 0.0;      // minimised forgetting-weighted squared residuals (s^2)
  double weight_n_ = 0.0;  // effective sample count: sum of lambda^k
  uint64_t updates_ = 0;
  uint64_t ignored_ = 0;
};

// The paper's regulation time t = Tro + Ttr - Tvr (s); negative means the VR arm is slower than
// the real arm plus the link (the paper's condition Tro + Ttr > Tvr is violated). Real-time safe.
[[nodiscard]] constexpr double regulationTime(double Tro_s, double Ttr_s, double Tvr_s) noexcept {
  return Tro_s + Ttr_s - Tvr_s;
}

}  // namespace tele
