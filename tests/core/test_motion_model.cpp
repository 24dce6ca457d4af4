// The motion-time model Fro(L) = a*L + b: the batch least-squares fit and its standard errors
// against answers computed another way, the recursive fit against the batch one and from a wrong
// start, and the paper's regulation time.
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "tele/core/error.hpp"
#include "tele/core/motion_model.hpp"

namespace {

using tele::fitMotionModel;
using tele::LinearFit;
using tele::MotionModel;
using tele::MotionModelRls;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// The paper's fit, which the simulated arm follows.
constexpr MotionModel kPaper{0.022765, 0.457812};
constexpr double kNoise_s = 0.005;

// Motions as the simulated arm makes them: L uniform in [2, 60] mm, time Fro(L) plus Gaussian
// noise drawn once per motion.
struct Motions {
  std::vector<double> L_mm, T_s;
};
Motions simulate(size_t n, uint64_t seed, MotionModel truth = kPaper, double noise_s = kNoise_s) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> L(2.0, 60.0);
  std::normal_distribution<double> e(0.0, noise_s);
  Motions m;
  for (size_t i = 0; i < n; ++i) {
    m.L_mm.push_back(L(rng));
    m.T_s.push_back(truth.timeS(m.L_mm.back()) + e(rng));
  }
  return m;
}

double relErr(double got, double want) {
  return std::abs(got - want) / std::abs(want);
}

}  // namespace

TEST_CASE("least squares on exactly linear data: exact a and b, zero errors, R^2 = 1") {
  // Small integers keep every intermediate exact in binary floating point.
  const std::vector<double> L = {0, 2, 4, 6, 8, 10};
  const std::vector<double> T = {1, 5, 9, 13, 17, 21};  // 2 L + 1
  const LinearFit f = fitMotionModel(L, T);
  CHECK(f.n == 6);
  CHECK(f.model.a_s_per_mm == 2.0);
  CHECK(f.model.b_s == 1.0);
  CHECK(f.a_se == 0.0);
  CHECK(f.b_se == 0.0);
  CHECK(f.residual_s == 0.0);
  CHECK(f.r2 == 1.0);
}

TEST_CASE("least squares against a hand-computed answer with residuals") {
  // L = {0, 1, 2, 3}, T = {1, 3, 2, 5}: mean L 1.5, mean T 2.75, Sxx = 5, Sxy = 5.5, Syy = 8.75,
  // so a = 1.1 and b = 2.75 - 1.1 * 1.5 = 1.1. Residuals -0.1, 0.8, -1.3, 0.6: SSR = 2.7,
  // s^2 = 2.7 / 2 = 1.35, se_a^2 = 1.35 / 5 = 0.27, se_b^2 = 1.35 (1/4 + 2.25/5) = 0.945,
  // R^2 = 1 - 2.7 / 8.75.
  const std::vector<double> L = {0, 1, 2, 3};
  const std::vector<double> T = {1, 3, 2, 5};
  const LinearFit f = fitMotionModel(L, T);
  CHECK(f.n == 4);
  CHECK(f.model.a_s_per_mm == doctest::Approx(1.1).epsilon(1e-14));
  CHECK(f.model.b_s == doctest::Approx(1.1).epsilon(1e-14));
  CHECK(f.residual_s == doctest::Approx(std::sqrt(1.35)).epsilon(1e-14));
  CHECK(f.a_se == doctest::Approx(std::sqrt(0.27)).epsilon(1e-14));
  CHECK(f.b_se == doctest::Approx(std::sqrt(0.945)).epsilon(1e-14));
  CHECK(f.r2 == doctest::Approx(1.0 - 2.7 / 8.75).epsilon(1e-14));
}

TEST_CASE("least squares agrees with the normal equations and s^2 (X'X)^-1 on noisy data") {
  const Motions m = simulate(25, 7);
  const LinearFit f = fitMotionModel(m.L_mm, m.T_s);
  // The matrix form: theta = (X'X)^-1 X'y, Cov = s^2 (X'X)^-1 with s^2 = |y - X theta|^2 / (n-2).
  Eigen::MatrixXd X(25, 2);
  Eigen::VectorXd y(25);
  for (int i = 0; i < 25; ++i) {
    X(i, 0) = m.L_mm[i];
    X(i, 1) = 1.0;
    y(i) = m.T_s[i];
  }
  const Eigen::Matrix2d XtX_inv = (X.transpose() * X).inverse();
  const Eigen::Vector2d theta = XtX_inv * X.transpose() * y;
  const double s2 = (y - X * theta).squaredNorm() / 23.0;
  const double sst = (y.array() - y.mean()).square().sum();
  CHECK(f.model.a_s_per_mm == doctest::Approx(theta(0)).epsilon(1e-10));
  CHECK(f.model.b_s == doctest::Approx(theta(1)).epsilon(1e-10));
  CHECK(f.a_se == doctest::Approx(std::sqrt(s2 * XtX_inv(0, 0))).epsilon(1e-8));
  CHECK(f.b_se == doctest::Approx(std::sqrt(s2 * XtX_inv(1, 1))).epsilon(1e-8));
  CHECK(f.residual_s == doctest::Approx(std::sqrt(s2)).epsilon(1e-8));
  CHECK(f.r2 == doctest::Approx(1.0 - s2 * 23.0 / sst).epsilon(1e-10));
  // 5 ms of noise on a line rising 1.3 s over the range: an almost perfect fit.
  CHECK(f.r2 > 0.999);
}

TEST_CASE("Monte Carlo: the spread of a and b over many calibrations matches the reported errors") {
  // One design (30 distances), many noise draws: the fitted a and b scatter with the standard
  // deviation that each calibration reports as its standard error.
  const Motions design = simulate(30, 1);
  constexpr int kRuns = 4000;
  std::mt19937_64 rng(99);
  std::normal_distribution<double> e(0.0, kNoise_s);
  double sum_a = 0, sum_a2 = 0, sum_b = 0, sum_b2 = 0, se_a2 = 0, se_b2 = 0;
  int covered_a = 0, covered_b = 0;
  std::vector<double> T(30);
  for (int r = 0; r < kRuns; ++r) {
    for (size_t i = 0; i < 30; ++i) T[i] = kPaper.timeS(design.L_mm[i]) + e(rng);
    const LinearFit f = fitMotionModel(design.L_mm, T);
    const double da = f.model.a_s_per_mm - kPaper.a_s_per_mm;
    const double db = f.model.b_s - kPaper.b_s;
    sum_a += da;
    sum_a2 += da * da;
    sum_b += db;
    sum_b2 += db * db;
    se_a2 += f.a_se * f.a_se;
    se_b2 += f.b_se * f.b_se;
    // Student's t with 28 degrees of freedom: 95 % of intervals of +-2.048 se hold the truth.
    covered_a += std::abs(da) <= 2.048 * f.a_se;
    covered_b += std::abs(db) <= 2.048 * f.b_se;
  }
  const double sd_a = std::sqrt(sum_a2 / kRuns - (sum_a / kRuns) * (sum_a / kRuns));
  const double sd_b = std::sqrt(sum_b2 / kRuns - (sum_b / kRuns) * (sum_b / kRuns));
  const double rms_se_a = std::sqrt(se_a2 / kRuns), rms_se_b = std::sqrt(se_b2 / kRuns);
  INFO("sd_a " << sd_a << " rms se_a " << rms_se_a << "; sd_b " << sd_b << " rms se_b "
               << rms_se_b);
  // The sample standard deviation of 4000 runs is good to about 1.1 %; allow 5 %.
  CHECK(relErr(sd_a, rms_se_a) < 0.05);
  CHECK(relErr(sd_b, rms_se_b) < 0.05);
  // Unbiased: the mean error is within 4 standard errors of the mean.
  CHECK(std::abs(sum_a / kRuns) < 4 * sd_a / std::sqrt(kRuns));
  CHECK(std::abs(sum_b / kRuns) < 4 * sd_b / std::sqrt(kRuns));
  // Coverage 0.95 +- 0.0034 (binomial); allow 0.935..0.965.
  CHECK(covered_a / double(kRuns) == doctest::Approx(0.95).epsilon(0.016));
  CHECK(covered_b / double(kRuns) == doctest::Approx(0.95).epsilon(0.016));
}

TEST_CASE("least squares refuses too few points, mismatched sizes, equal distances, NaN") {
  const std::vector<double> two = {1, 2};
  const std::vector<double> three = {1, 2, 3};
  const std::vector<double> four = {1, 2, 3, 4};
  CHECK_THROWS_AS(fitMotionModel(two, two), tele::Error);
  CHECK_THROWS_WITH(fitMotionModel(two, two), doctest::Contains("at least 3 samples"));
  CHECK_THROWS_WITH(fitMotionModel(three, four), doctest::Contains("3 distances but 4 times"));
  const std::vector<double> same = {5, 5, 5, 5};
  CHECK_THROWS_WITH(fitMotionModel(same, four), doctest::Contains("slope is undetermined"));
  CHECK_THROWS_WITH(fitMotionModel(std::vector<double>{1, kNaN, 3}, three),
                    doctest::Contains("sample 2 is not finite"));
  CHECK_THROWS_WITH(fitMotionModel(three, std::vector<double>{1, 2, kInf}),
                    doctest::Contains("sample 3 is not finite"));
}

TEST_CASE("R^2 is 1 for a flat but exact fit") {
  const std::vector<double> L = {1, 2, 3};
  const std::vector<double> T = {0.5, 0.5, 0.5};
  const LinearFit f = fitMotionModel(L, T);
  CHECK(f.model.a_s_per_mm == 0.0);
  CHECK(f.model.b_s == 0.5);
  CHECK(f.r2 == 1.0);
}

TEST_CASE(
    "RLS at lambda = 1 is the prior-weighted least squares; with a diffuse prior, the batch fit") {
  const Motions m = simulate(30, 3);
  const MotionModel start{0.05, 2.0};
  for (const double p : {1.0, 1e6}) {
    INFO("P = diag(" << p << ", " << p << ")");
    MotionModelRls rls(start, p, p);
    for (size_t i = 0; i < m.L_mm.size(); ++i) rls.update(m.L_mm[i], m.T_s[i]);
    CHECK(rls.updates() == 30);
    CHECK(rls.ignored() == 0);
    // What RLS computes in closed form: theta = (X'X + P0^-1)^-1 (X'y + P0^-1 theta0).
    Eigen::Matrix2d A = Eigen::Matrix2d::Identity() / p;
    Eigen::Vector2d r = A * Eigen::Vector2d(start.a_s_per_mm, start.b_s);
    for (size_t i = 0; i < m.L_mm.size(); ++i) {
      const Eigen::Vector2d x(m.L_mm[i], 1.0);
      A += x * x.transpose();
      r += x * m.T_s[i];
    }
    const Eigen::Vector2d theta = A.inverse() * r;
    CHECK(rls.model().a_s_per_mm == doctest::Approx(theta(0)).epsilon(1e-9));
    CHECK(rls.model().b_s == doctest::Approx(theta(1)).epsilon(1e-9));
  }
  // P = 1e6: the prior weighs as much as a millionth of a sample, so the batch fit's estimates
  // and standard errors within a few parts per million.
  MotionModelRls rls(start, 1e6, 1e6);
  for (size_t i = 0; i < m.L_mm.size(); ++i) rls.update(m.L_mm[i], m.T_s[i]);
  const LinearFit f = fitMotionModel(m.L_mm, m.T_s);
  CHECK(rls.model().a_s_per_mm == doctest::Approx(f.model.a_s_per_mm).epsilon(1e-5));
  CHECK(rls.model().b_s == doctest::Approx(f.model.b_s).epsilon(1e-5));
  CHECK(rls.aSd() == doctest::Approx(f.a_se).epsilon(1e-4));
  CHECK(rls.bSd() == doctest::Approx(f.b_se).epsilon(1e-4));
  CHECK(rls.residualVariance() == doctest::Approx(f.residual_s * f.residual_s).epsilon(1e-4));
}

TEST_CASE("RLS from a doubled start reaches 5 % of the true a and b within 20 motions") {
  const MotionModel doubled{2 * kPaper.a_s_per_mm, 2 * kPaper.b_s};
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    INFO("seed " << seed);
    const Motions m = simulate(40, seed);
    auto rls = MotionModelRls::fromGuess(doubled);
    int first_within = -1;
    for (size_t i = 0; i < m.L_mm.size(); ++i) {
      rls.update(m.L_mm[i], m.T_s[i]);
      const bool within = relErr(rls.model().a_s_per_mm, kPaper.a_s_per_mm) < 0.05 &&
                          relErr(rls.model().b_s, kPaper.b_s) < 0.05;
      if (within && first_within < 0) first_within = static_cast<int>(i) + 1;
      // From the 20th motion on it stays there.
      if (i + 1 >= 20) {
        INFO("after " << i + 1 << " motions: a " << rls.model().a_s_per_mm << ", b "
                      << rls.model().b_s);
        CHECK(within);
      }
    }
    CHECK(first_within > 0);
    CHECK(first_within <= 20);
    // Its own error estimate is meaningful by then: the truth is within 4 standard deviations.
    CHECK(std::abs(rls.model().a_s_per_mm - kPaper.a_s_per_mm) < 4 * rls.aSd());
    CHECK(std::abs(rls.model().b_s - kPaper.b_s) < 4 * rls.bSd());
  }
}

TEST_CASE("RLS with forgetting follows an arm that slows down") {
  // 40 motions of the paper's arm, then the arm gets 30 % slower in both terms.
  const MotionModel slower{1.3 * kPaper.a_s_per_mm, 1.3 * kPaper.b_s};
  const Motions before = simulate(40, 11), after = simulate(60, 12, slower);
  auto forgetting = MotionModelRls::fromGuess(kPaper, 0.9);
  auto remembering = MotionModelRls::fromGuess(kPaper, 1.0);
  for (size_t i = 0; i < 40; ++i) {
    forgetting.update(before.L_mm[i], before.T_s[i]);
    remembering.update(before.L_mm[i], before.T_s[i]);
  }
  for (size_t i = 0; i < 60; ++i) {
    forgetting.update(after.L_mm[i], after.T_s[i]);
    remembering.update(after.L_mm[i], after.T_s[i]);
  }
  CHECK(relErr(forgetting.model().a_s_per_mm, slower.a_s_per_mm) < 0.05);
  CHECK(relErr(forgetting.model().b_s, slower.b_s) < 0.05);
  // Without forgetting, the 40 old motions still pull the estimate back.
  CHECK(relErr(remembering.model().b_s, slower.b_s) > 0.05);
}

TEST_CASE("RLS with forgetting does not wind up on motions of a single length") {
  // 10000 motions of exactly 30 mm from a wrong start leave a and b separately unobserved;
  // forgetting alone would inflate that direction of the covariance by 0.9^-10000 (infinite).
  auto rls = MotionModelRls::fromGuess(MotionModel{2 * kPaper.a_s_per_mm, 2 * kPaper.b_s}, 0.9);
  for (int i = 0; i < 10000; ++i) rls.update(30.0, kPaper.timeS(30.0));
  CHECK(std::isfinite(rls.model().a_s_per_mm));
  CHECK(std::isfinite(rls.model().b_s));
  CHECK(rls.model().timeS(30.0) == doctest::Approx(kPaper.timeS(30.0)).epsilon(1e-6));
  // A few motions of other lengths then pin both terms down.
  for (const double L : {5.0, 55.0, 12.0, 45.0, 20.0}) rls.update(L, kPaper.timeS(L));
  CHECK(relErr(rls.model().a_s_per_mm, kPaper.a_s_per_mm) < 1e-3);
  CHECK(relErr(rls.model().b_s, kPaper.b_s) < 1e-3);
}

TEST_CASE("RLS ignores and counts non-finite or negative samples") {
  auto rls = MotionModelRls::fromGuess(kPaper);
  for (const auto& [L, T] : std::vector<std::pair<double, double>>{
           {kNaN, 1.0}, {10.0, kNaN}, {kInf, 1.0}, {10.0, -kInf}, {-1.0, 1.0}, {10.0, -0.1}}) {
    rls.update(L, T);
  }
  CHECK(rls.ignored() == 6);
  CHECK(rls.updates() == 0);
  CHECK(rls.model().a_s_per_mm == kPaper.a_s_per_mm);
  CHECK(rls.model().b_s == kPaper.b_s);
  // No error estimate before there is a degree of freedom.
  CHECK(std::isnan(rls.aSd()));
  rls.update(10.0, 0.7);
  rls.update(50.0, 1.6);
  CHECK(rls.updates() == 2);
  CHECK(std::isnan(rls.bSd()));
  rls.update(30.0, 1.14);
  CHECK(std::isfinite(rls.aSd()));
  CHECK(std::isfinite(rls.bSd()));
}

TEST_CASE("RLS refuses a bad prior or forgetting factor") {
  CHECK_THROWS_AS(MotionModelRls(kPaper, 0.0, 1.0), tele::Error);
  CHECK_THROWS_AS(MotionModelRls(kPaper, 1.0, kNaN), tele::Error);
  CHECK_THROWS_AS(MotionModelRls(kPaper, 1.0, 1.0, 0.0), tele::Error);
  CHECK_THROWS_AS(MotionModelRls(kPaper, 1.0, 1.0, 1.01), tele::Error);
  CHECK_THROWS_AS(MotionModelRls(MotionModel{kNaN, 0.5}, 1.0, 1.0), tele::Error);
  CHECK_NOTHROW(MotionModelRls(kPaper, 1.0, 1.0, 1.0));
}

TEST_CASE("the paper's regulation time t = Tro + Ttr - Tvr") {
  static_assert(tele::regulationTime(1.0, 0.25, 0.5) == 0.75);
  // A 30 mm motion of the paper's arm over a 5 ms link, the VR arm animating in 0.3 s.
  const double Tro = kPaper.timeS(30.0);
  CHECK(tele::regulationTime(Tro, 0.005, 0.3) == doctest::Approx(Tro + 0.005 - 0.3));
  // A VR arm slower than the real arm and the link: negative, the paper's condition broken.
  CHECK(tele::regulationTime(0.5, 0.005, 0.6) < 0.0);
  CHECK(tele::regulationTime(0.5, 0.25, 0.75) == 0.0);
}
