#include "tele/core/motion_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "tele/core/error.hpp"

namespace tele {

LinearFit fitMotionModel(std::span<const double> L_mm, std::span<const double> T_s) {
  // Refuse what has no unique line through it before computing anything.
  if (L_mm.size() != T_s.size()) {
    throw Error("motion model fit: " + std::to_string(L_mm.size()) + " distances but " +
                std::to_string(T_s.size()) + " times");
  }
  const size_t n = L_mm.size();
  if (n < 3) {
    throw Error("motion model fit: needs at least 3 samples for a line and its errors (got " +
                std::to_string(n) + ")");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(L_mm[i]) || !std::isfinite(T_s[i])) {
      throw Error("motion model fit: sample " + std::to_string(i + 1) + " is not finite (L = " +
                  std::to_string(L_mm[i]) + " mm, T = " + std::to_string(T_s[i]) + " s)");
    }
  }
  if (std::all_of(L_mm.begin(), L_mm.end(), [&](double L) { return L == L_mm[0]; })) {
    throw Error("motion model fit: every distance is " + std::to_string(L_mm[0]) +
                " mm, so the slope is undetermined");
  }

  // Centred sums: the usual closed form, without the cancellation of raw sums of squares.
  const double nd = static_cast<double>(n);
  double L_mean = 0.0, T_mean = 0.0;
  for (size_t i = 0; i < n; ++i) {
    L_mean += L_mm[i];
    T_mean += T_s[i];
  }
  L_mean /= nd;
  T_mean /= nd;
  double Sxx = 0.0, Sxy = 0.0, Syy = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double dx = L_mm[i] - L_mean, dy = T_s[i] - T_mean;
    Sxx += dx * dx;
    Sxy += dx * dy;
    Syy += dy * dy;
  }

  LinearFit fit;
  fit.n = n;
  fit.model.a_s_per_mm = Sxy / Sxx;
  fit.model.b_s = T_mean - fit.model.a_s_per_mm * L_mean;

  // Residuals summed directly rather than as Syy - a*Sxy, which cancels on a near-exact fit.
  double ssr = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double r = T_s[i] - fit.model.timeS(L_mm[i]);
    ssr += r * r;
  }
  const double s2 = ssr / (nd - 2.0);
  fit.residual_s = std::sqrt(s2);
  fit.a_se = std::sqrt(s2 / Sxx);
  fit.b_se = std::sqrt(s2 * (1.0 / nd + L_mean * L_mean / Sxx));
  fit.r2 = Syy > 0.0 ? std::clamp(1.0 - ssr / Syy, 0.0, 1.0) : 1.0;
  return fit;
}

MotionModelRls::MotionModelRls(MotionModel initial, double p_a, double p_b, double lambda)
    : model_(initial), p_aa_(p_a), p_bb_(p_b), p_trace_max_(p_a + p_b), lambda_(lambda) {
  if (!(std::isfinite(p_a) && p_a > 0.0) || !(std::isfinite(p_b) && p_b > 0.0)) {
    throw Error("motion model RLS: the initial covariance must be finite and positive (p_a = " +
                std::to_string(p_a) + ", p_b = " + std::to_string(p_b) + ")");
  }
  if (!(lambda > 0.0 && lambda <= 1.0)) {
    throw Error("motion model RLS: the forgetting factor must be in (0, 1] (got " +
                std::to_string(lambda) + ")");
  }
  if (!std::isfinite(initial.a_s_per_mm) || !std::isfinite(initial.b_s)) {
    throw Error("motion model RLS: the initial model is not finite");
  }
}

MotionModelRls MotionModelRls::fromGuess(MotionModel guess, double lambda) {
  const double p_a = (kGuessSdA / kGuessNoiseS) * (kGuessSdA / kGuessNoiseS);
  const double p_b = (kGuessSdB / kGuessNoiseS) * (kGuessSdB / kGuessNoiseS);
  return MotionModelRls(guess, p_a, p_b, lambda);
}

// Real-time safe.
void MotionModelRls::update(double L_mm, double T_s) noexcept {
  if (!std::isfinite(L_mm) || !std::isfinite(T_s) || L_mm < 0.0 || T_s < 0.0) {
    ++ignored_;
    return;
  }
  // Gain for the regressor x = (L, 1): K = P x / (lambda + x' P x).
  const double Px_a = p_aa_ * L_mm + p_ab_;
  const double Px_b = p_ab_ * L_mm + p_bb_;
  const double denom = lambda_ + L_mm * Px_a + Px_b;
  const double e = T_s - model_.timeS(L_mm);  // a-priori prediction error

  model_.a_s_per_mm += Px_a / denom * e;
  model_.b_s += Px_b / denom * e;

  // P <- (P - P x x' P / denom) / lambda, written out for the symmetric 2x2 case.
  double aa = p_aa_ - Px_a * Px_a / denom;
  double ab = p_ab_ - Px_a * Px_b / denom;
  double bb = p_bb_ - Px_b * Px_b / denom;
  // Forgetting inflates the directions that the samples do not excite (all motions of one
  // length, say) without bound; stop inflating once the covariance is back at its initial size,
  // so that one unusual motion cannot throw the model far off.
  if (lambda_ < 1.0 && (aa + bb) / lambda_ <= p_trace_max_) {
    aa /= lambda_;
    ab /= lambda_;
    bb /= lambda_;
  }
  p_aa_ = aa;
  p_ab_ = ab;
  p_bb_ = bb;

  // The minimised cost grows by the a-priori error weighted by its predicted variance.
  cost_ = lambda_ * cost_ + lambda_ * e * e / denom;
  weight_n_ = lambda_ * weight_n_ + 1.0;
  ++updates_;
}

// Real-time safe.
double MotionModelRls::residualVariance() const noexcept {
  const double dof = weight_n_ - 2.0;
  // Within rounding of 2 effective samples is no degree of freedom (lambda = 1, two updates).
  if (!(dof > 1e-9)) return std::numeric_limits<double>::quiet_NaN();
  return cost_ / dof;
}

// Real-time safe.
double MotionModelRls::aSd() const noexcept {
  return std::sqrt(p_aa_ * residualVariance());
}

// Real-time safe.
double MotionModelRls::bSd() const noexcept {
  return std::sqrt(p_bb_ * residualVariance());
}

}  // namespace tele
