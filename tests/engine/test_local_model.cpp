// The local model's parts on their own (engine/src/surface_estimator.hpp, local_model.hpp): the
// slave's estimator learns a surface's plane and contact law from force and position alone, and
// lowers a plane the tool passed freely; the master's model starts from its (wrong) prior, blends
// estimates in without a force step, drops late ones and falls back on a refused one.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "local_model.hpp"
#include "surface_estimator.hpp"
#include "tele/config/profile.hpp"

using tele::Vec3;
using tele::detail::LocalModel;
using tele::detail::SurfaceEstimator;

namespace {

constexpr int64_t kTickNs = 1'000'000;

// A tool pressing a tilted plane through the point c with outward normal n: the law
// f = k d + b d' along n (d the depth of the tool's centre), the sensor's noise on every axis.
struct Surface {
  Vec3 n = Vec3::UnitZ();
  Vec3 c = Vec3(0.4, 0.0, 0.01);
  double k = 2667.0;
  double b = 30.0;
  double noise_N = 0.02;
  std::mt19937 rng{7};
  double d_prev = 0.0;

  Vec3 force(const Vec3& p) {
    const double d = n.dot(c - p);
    const double rate = (d - d_prev) / 1e-3;
    d_prev = d;
    std::normal_distribution<double> noise(0.0, noise_N);
    const Vec3 e(noise(rng), noise(rng), noise(rng));
    return (d > 0.0 ? std::max(0.0, k * d + b * rate) : 0.0) * n + e;
  }
};

// Presses for `seconds`: approach from 5 mm above, then a depth varying between 1 and 3 mm at
// 1 Hz (the operator's push is never quite steady).
void press(SurfaceEstimator& est, Surface& s, double seconds, int64_t& t) {
  for (int i = 0; i < static_cast<int>(seconds * 1000); ++i) {
    const double ts = i * 1e-3;
    const double depth =
        ts < 0.5 ? -0.005 + 0.014 * ts : 0.002 + 0.001 * std::sin(2.0 * M_PI * (ts - 0.5));
    const Vec3 p = s.c - depth * s.n;
    est.observe(s.force(p), p, t);
    t += kTickNs;
  }
}

}  // namespace

TEST_CASE("the estimator learns a tilted surface's plane, stiffness and damping from contact") {
  Surface s;
  s.n = Vec3(0.3, 0.0, 1.0).normalized();
  SurfaceEstimator est(SurfaceEstimator::Params{});
  int64_t t = 0;
  press(est, s, 3.0, t);
  CHECK(est.inContact());
  CHECK(est.normal().dot(s.n) > 0.999);
  CHECK(est.stiffness() == doctest::Approx(s.k).epsilon(0.05));
  CHECK(est.damping() == doctest::Approx(s.b).epsilon(0.3));
  CHECK(std::abs(s.n.dot(est.point() - s.c)) < 1e-4);
  CHECK((est.point() - s.c).norm() < 0.005);
  CHECK(est.confidence() > 0.9);
  const tele::net::ModelUpdateMsg m = est.message(t);
  CHECK(m.touched);
  CHECK(m.in_contact);
  CHECK(m.episodes == 1);
  CHECK(m.stiffness_N_per_m == est.stiffness());
  CHECK(m.force_N > 2.0);
  CHECK(m.check() == tele::net::DecodeError::kOk);
}

TEST_CASE("the estimator follows a softer surface, and lowers a plane the tool passed freely") {
  Surface s;
  SurfaceEstimator est(SurfaceEstimator::Params{});
  int64_t t = 0;
  press(est, s, 2.0, t);
  CHECK(est.point().z() == doctest::Approx(0.01).epsilon(0.01));
  // Lift off: the contact ends.
  for (int i = 0; i < 50; ++i) {
    const Vec3 p = s.c + Vec3(0, 0, 0.005);
    est.observe(s.force(p), p, t);
    t += kTickNs;
  }
  CHECK_FALSE(est.inContact());
  // The surface went 4 mm lower and softer: free motion past the old plane lowers it, the next
  // contact learns the new law.
  s.c.z() -= 0.004;
  s.k = 800.0;
  press(est, s, 3.0, t);
  CHECK(est.point().z() == doctest::Approx(0.006).epsilon(0.02));
  CHECK(est.stiffness() == doctest::Approx(800.0).epsilon(0.05));
  CHECK(est.json()["vacated"].get<uint64_t>() > 0);
  CHECK(est.json()["episodes"].get<uint32_t>() == 2);
}

TEST_CASE("the estimator drops readings that are not numbers and starts the rate after a gap") {
  Surface s;
  SurfaceEstimator est(SurfaceEstimator::Params{});
  int64_t t = 0;
  press(est, s, 2.0, t);
  const double k = est.stiffness();
  est.observe(Vec3(NAN, 0, 1), s.c, t += kTickNs);
  est.observe(Vec3(0, 0, 1), Vec3(INFINITY, 0, 0), t += kTickNs);
  CHECK(est.json()["samples_rejected"].get<uint64_t>() == 2);
  CHECK(est.normal().allFinite());
  CHECK(est.stiffness() == k);
  // A second's silence, then the tool 1 mm deeper: no rate across the gap, no jump in the law.
  const Vec3 p = s.c - 0.003 * s.n;
  est.observe(s.force(p), p, t += 1'000'000'000);
  CHECK(est.stiffness() == k);
  CHECK(est.message(t).check() == tele::net::DecodeError::kOk);
}

TEST_CASE("updates go every 10 ms while the estimate moves and every 100 ms at rest") {
  SurfaceEstimator est(SurfaceEstimator::Params{});
  CHECK(est.due(0));
  // Free motion: the first position bounds the surface from above; staying above it moves
  // nothing.
  est.observe(Vec3::Zero(), Vec3(0, 0, 0.2), 0);
  (void)est.message(0);
  est.observe(Vec3::Zero(), Vec3(0, 0, 0.3), 1);
  CHECK_FALSE(est.due(SurfaceEstimator::kFastNs));
  CHECK(est.due(SurfaceEstimator::kSlowNs));
  // In contact the estimate moves with every sample.
  est.observe(Vec3(0, 0, 1.0), Vec3(0, 0, 0.01), 2);
  CHECK(est.due(SurfaceEstimator::kFastNs));
}

namespace {

tele::Profile modelProfile() {
  tele::Profile p = tele::loadProfile("stability", {"control.architecture=local_model"});
  return p;
}

tele::net::ModelUpdateMsg estimate(uint32_t seq, double z, double k) {
  tele::net::ModelUpdateMsg m;
  m.estimate_seq = seq;
  m.episodes = 1;
  m.in_contact = true;
  m.touched = true;
  m.normal = Vec3::UnitZ();
  m.point = Vec3(0.4, 0.0, z);
  m.stiffness_N_per_m = k;
  m.confidence = 0.95;
  return m;
}

}  // namespace

TEST_CASE("the master renders its prior, then blends an estimate in without a step") {
  const tele::Profile p = modelProfile();
  LocalModel model(p);
  const double r = p.world.tip_radius_m;
  const double k0 = p.control.model_prior_stiffness_N_per_m;
  int64_t t = 0;
  // Above the prior's table: nothing; 2 mm into it: the prior's stiffness.
  CHECK(model.force(Vec3(0.4, 0, r + 0.001), true, t).isZero());
  Vec3 f;
  for (int i = 0; i < 20; ++i) f = model.force(Vec3(0.4, 0, r - 0.002), true, t += kTickNs);
  CHECK(f.z() == doctest::Approx(k0 * 0.002).epsilon(0.01));
  CHECK(f.head<2>().norm() < 1e-9);
  // The slave measured a surface 3x stiffer, 0.5 mm higher: the force grows to it smoothly.
  REQUIRE(model.offer(estimate(1, r + 0.0005, 3.0 * k0), t) == LocalModel::Offer::kAccepted);
  double step_max = 0.0;
  for (int i = 0; i < 2000; ++i) {
    const Vec3 g = model.force(Vec3(0.4, 0, r - 0.002), true, t += kTickNs);
    step_max = std::max(step_max, (g - f).norm());
    f = g;
  }
  CHECK(f.z() == doctest::Approx(3.0 * k0 * 0.0025).epsilon(0.01));
  // The 5.5 N change comes in at the rate bound (10 N/s): 10 mN per tick at most.
  CHECK(step_max <= p.control.model_force_rate_N_per_s * 1e-3 + 1e-9);
  CHECK(model.shown().stiffness_N_per_m == doctest::Approx(3.0 * k0).epsilon(0.01));
  CHECK(model.json()["first_convergence_ms"].get<double>() > 0.0);
  CHECK(model.json()["first_convergence_ms"].get<double>() < 1000.0);
  // Not anchored: no force.
  CHECK(model.force(Vec3(0.4, 0, r - 0.002), false, t += kTickNs).isZero());
}

TEST_CASE("late estimates are dropped; one out of bounds is refused and the master falls back") {
  const tele::Profile p = modelProfile();
  LocalModel model(p);
  const double r = p.world.tip_radius_m;
  int64_t t = 0;
  CHECK(model.offer(estimate(5, r, 2000.0), t) == LocalModel::Offer::kAccepted);
  CHECK(model.offer(estimate(4, r + 0.05, 2000.0), t) == LocalModel::Offer::kStale);
  CHECK(model.offer(estimate(5, r + 0.05, 2000.0), t) == LocalModel::Offer::kStale);
  CHECK_FALSE(model.fallback());
  // A stiffness beyond what the master accepts: refused, the measured force is rendered instead.
  CHECK(model.offer(estimate(6, r, p.control.model_max_stiffness_N_per_m * 2.0), t) ==
        LocalModel::Offer::kRefused);
  CHECK(model.fallback());
  CHECK(model.offer(estimate(7, r, p.control.model_min_stiffness_N_per_m * 0.5), t) ==
        LocalModel::Offer::kRefused);
  CHECK(model.fallback());
  // The refused law never reached the rendering.
  for (int i = 0; i < 1000; ++i) (void)model.force(Vec3(0.4, 0, r - 0.001), true, t += kTickNs);
  CHECK(model.shown().stiffness_N_per_m == doctest::Approx(2000.0).epsilon(0.01));
  CHECK(model.shown().fallback);
  // A good estimate ends the fallback.
  CHECK(model.offer(estimate(8, r, 2500.0), t) == LocalModel::Offer::kAccepted);
  CHECK_FALSE(model.fallback());
  // Damping beyond any real surface's: refused too.
  tele::net::ModelUpdateMsg damped = estimate(9, r, 2500.0);
  damped.damping_Ns_per_m = 5000.0;
  CHECK(model.offer(damped, t) == LocalModel::Offer::kRefused);
  CHECK(model.offer(estimate(10, r, 2500.0), t) == LocalModel::Offer::kAccepted);
  // A restarted slave counts from 1 again: far behind is new, not late.
  CHECK(model.offer(estimate(5000, r, 2500.0), t) == LocalModel::Offer::kAccepted);
  CHECK(model.offer(estimate(1, r, 2400.0), t) == LocalModel::Offer::kAccepted);
  const auto j = model.json()["estimates"];
  CHECK(j["accepted"].get<uint64_t>() == 5);
  CHECK(j["stale"].get<uint64_t>() == 2);
  CHECK(j["refused"].get<uint64_t>() == 3);
}

TEST_CASE("before any touch, only free motion below the prior's plane lowers it") {
  const tele::Profile p = modelProfile();
  LocalModel model(p);
  tele::net::ModelUpdateMsg m;
  m.estimate_seq = 1;
  m.touched = false;
  m.normal = Vec3::UnitZ();
  m.point = Vec3(0.4, 0.1, -0.003);  // the tool was there, free
  m.stiffness_N_per_m = 1e5;         // not used before a touch, not checked
  REQUIRE(model.offer(m, 0) == LocalModel::Offer::kAccepted);
  for (int i = 0; i < 2000; ++i) (void)model.force(Vec3(0.4, 0, 0.5), true, i * kTickNs);
  CHECK(model.shown().point.z() == doctest::Approx(-0.003).epsilon(0.01));
  CHECK(model.shown().stiffness_N_per_m ==
        doctest::Approx(p.control.model_prior_stiffness_N_per_m));
}
