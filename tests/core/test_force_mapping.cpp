#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "tele/core/force_mapping.hpp"

namespace {

using tele::ForceMapping;
using tele::ForceMappingParams;
using tele::Quat;
using tele::Vec3;
using tele::Wrench;

constexpr double kTol = 1e-12;
constexpr double kPi = std::numbers::pi;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Quat axisAngle(double angle_rad, const Vec3& axis) {
  return Quat(Eigen::AngleAxisd(angle_rad, axis.normalized()));
}

Wrench wrench(const Vec3& f, const Vec3& t = Vec3::Zero()) {
  Wrench w;
  w.force_N = f;
  w.torque_Nm = t;
  return w;
}

// Plain frame change and scale: no clamp, no rate limit.
ForceMappingParams plainParams() {
  ForceMappingParams p;
  p.force_scale = 1.0;
  p.max_force_N = 1e9;
  p.max_force_rate_N_per_s = 0.0;
  return p;
}

bool near(const Vec3& a, const Vec3& b, double tol = kTol) {
  return (a - b).norm() <= tol;
}

}  // namespace

TEST_CASE("force mapping: sensor frame -> base frame -> device frame") {
  ForceMappingParams p = plainParams();
  p.R_base_device = axisAngle(kPi / 2, Vec3::UnitZ());  // device x is base y
  ForceMapping fm(p);
  const Quat R_base_sensor = axisAngle(kPi / 2, Vec3::UnitX());  // sensor z is base -y

  // Sensor +z -> base -y -> device -x.
  CHECK(near(fm.map(wrench(Vec3(0, 0, 1)), R_base_sensor, 0.001), Vec3(-1, 0, 0)));
  // Sensor +x -> base +x -> device -y.
  CHECK(near(fm.map(wrench(Vec3(2, 0, 0)), R_base_sensor, 0.001), Vec3(0, -2, 0)));

  // A general case against the composition written out.
  const Quat Rbs = axisAngle(0.7, Vec3(1, -2, 0.5));
  const Vec3 f_sensor(0.3, -1.2, 2.0);
  const Vec3 expected = p.R_base_device.conjugate() * (Rbs * f_sensor);
  CHECK(near(fm.map(wrench(f_sensor), Rbs, 0.001), expected));
  CHECK(near(fm.last(), expected));
  CHECK(fm.clampCount() == 0);
  CHECK(fm.rateLimitCount() == 0);
}

TEST_CASE("force mapping: the force is scaled and the torque dropped") {
  ForceMappingParams p = plainParams();
  p.force_scale = 0.25;
  ForceMapping fm(p);
  CHECK(near(fm.map(wrench(Vec3::Zero(), Vec3(5, -3, 2)), Quat::Identity(), 0.001), Vec3::Zero()));
  CHECK(near(fm.map(wrench(Vec3(4, 0, -8), Vec3(5, -3, 2)), Quat::Identity(), 0.001),
             Vec3(1, 0, -2)));
}

TEST_CASE("force mapping: the clamp keeps the direction and is counted") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  ForceMapping fm(p);

  const Vec3 below(1.0, -2.0, 2.0);  // |f| = 3
  CHECK(near(fm.map(wrench(below), Quat::Identity(), 0.001), below));
  CHECK(fm.clampCount() == 0);

  const Vec3 big(30.0, 40.0, 0.0);  // |f| = 50
  const Vec3 out = fm.map(wrench(big), Quat::Identity(), 0.001);
  CHECK(out.norm() == doctest::Approx(3.3).epsilon(1e-12));
  CHECK(near(out.normalized(), big.normalized()));
  CHECK(fm.clampCount() == 1);

  fm.map(wrench(-big), Quat::Identity(), 0.001);
  CHECK(fm.clampCount() == 2);
  CHECK(near(fm.last(), -out));
}

TEST_CASE("force mapping: the rate limit bounds the change per dt and is counted") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 2000.0;  // 2 N per ms
  ForceMapping fm(p);

  const Vec3 target(3.0, 0.0, 0.0);
  CHECK(near(fm.map(wrench(target), Quat::Identity(), 0.001), Vec3(2.0, 0, 0)));
  CHECK(fm.rateLimitCount() == 1);
  // The remaining 1 N fits in one step.
  CHECK(near(fm.map(wrench(target), Quat::Identity(), 0.001), target));
  CHECK(fm.rateLimitCount() == 1);

  // A shorter dt allows a proportionally smaller step, in the direction of the change.
  const Vec3 out = fm.map(wrench(Vec3(0, 3.0, 0)), Quat::Identity(), 0.0001);
  const Vec3 step = out - target;
  CHECK(step.norm() == doctest::Approx(0.2).epsilon(1e-12));
  CHECK(near(step.normalized(), Vec3(-1, 1, 0).normalized()));
  CHECK(fm.rateLimitCount() == 2);

  // dt <= 0 means no limit (first call after a restart).
  CHECK(near(fm.map(wrench(Vec3(0, -3.0, 0)), Quat::Identity(), 0.0), Vec3(0, -3.0, 0)));
  CHECK(fm.rateLimitCount() == 2);
}

TEST_CASE("force mapping: clamp then rate limit never exceeds the maximum") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 2000.0;
  ForceMapping fm(p);
  for (int i = 0; i < 20; ++i) {
    const double sign = (i % 2) ? -1.0 : 1.0;
    const Vec3 out = fm.map(wrench(Vec3(sign * 100, 50, -20)), Quat::Identity(), 0.001);
    CHECK(out.norm() <= 3.3 + 1e-12);
    CHECK(fm.clampCount() == static_cast<uint64_t>(i + 1));
  }
}

TEST_CASE("force mapping: fadeToZero ramps down at the rate limit") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 2000.0;
  ForceMapping fm(p);
  fm.map(wrench(Vec3(0, 0, 3.0)), Quat::Identity(), 0.0);
  REQUIRE(near(fm.last(), Vec3(0, 0, 3.0)));
  const uint64_t limited = fm.rateLimitCount();

  CHECK(near(fm.fadeToZero(0.001), Vec3(0, 0, 1.0)));
  CHECK(fm.rateLimitCount() == limited + 1);
  CHECK(near(fm.fadeToZero(0.001), Vec3::Zero()));
  CHECK(near(fm.fadeToZero(0.001), Vec3::Zero()));
  CHECK(fm.rateLimitCount() == limited + 1);
  CHECK(near(fm.last(), Vec3::Zero()));

  // Without a rate limit the fade is immediate.
  ForceMapping instant(plainParams());
  instant.map(wrench(Vec3(1, 2, 3)), Quat::Identity(), 0.001);
  CHECK(near(instant.fadeToZero(0.001), Vec3::Zero()));
}

TEST_CASE("force mapping: fadeToZero with a minimum rate ends in time whatever the rate limit") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 10.0;  // a slow limit: 3 N would take 300 ms
  ForceMapping fm(p);
  for (int i = 0; i < 1000; ++i) fm.map(wrench(Vec3(0, 3.0, 0)), Quat::Identity(), 0.001);
  REQUIRE(near(fm.last(), Vec3(0, 3.0, 0)));
  // 3 N in 6 ms: 500 N/s, faster than the limit, so it sets the pace: 0.5 N a tick.
  int ticks = 0;
  while (fm.last().norm() > 0.0 && ticks < 100) {
    const double before = fm.last().norm();
    const Vec3 f = fm.fadeToZero(0.001, 3.0 / 0.006);
    CHECK(before - f.norm() <= 0.5 + 1e-9);
    CHECK(f.y() >= 0.0);  // the direction kept, never past zero
    ++ticks;
  }
  CHECK(ticks == 6);
  // A minimum slower than the limit leaves the limit in charge.
  for (int i = 0; i < 1000; ++i) fm.map(wrench(Vec3(0, 3.0, 0)), Quat::Identity(), 0.001);
  CHECK(near(fm.fadeToZero(0.001, 1.0), Vec3(0, 2.99, 0), 1e-9));
  // Without a rate limit the fade stays immediate.
  ForceMapping instant(plainParams());
  instant.map(wrench(Vec3(1, 2, 3)), Quat::Identity(), 0.001);
  CHECK(near(instant.fadeToZero(0.001, 5.0), Vec3::Zero()));
}

TEST_CASE("force mapping: non-finite input gives zero") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  ForceMapping fm(p);
  for (const Vec3& f : {Vec3(kNaN, 0, 0), Vec3(0, kInf, 0), Vec3(0, 0, -kInf)}) {
    const Vec3 out = fm.map(wrench(f), Quat::Identity(), 0.001);
    CHECK(out.allFinite());
    CHECK(near(out, Vec3::Zero()));
  }
  // A bad orientation is as bad as a bad force.
  const Quat bad(kNaN, 0, 0, 0);
  CHECK(near(fm.map(wrench(Vec3(1, 0, 0)), bad, 0.001), Vec3::Zero()));
  // A large but finite spike is clamped, not zeroed.
  CHECK(fm.map(wrench(Vec3(1e6, 0, 0)), Quat::Identity(), 0.001).norm() == doctest::Approx(3.3));
}

TEST_CASE("force mapping: non-finite input ramps an active force down, never to NaN") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 2000.0;
  ForceMapping fm(p);
  fm.map(wrench(Vec3(3.0, 0, 0)), Quat::Identity(), 0.0);
  const Vec3 out = fm.map(wrench(Vec3(kNaN, 0, 0)), Quat::Identity(), 0.001);
  CHECK(near(out, Vec3(1.0, 0, 0)));
}

TEST_CASE("force mapping: a non-finite dt does not poison the state") {
  ForceMappingParams p = plainParams();
  p.max_force_N = 3.3;
  p.max_force_rate_N_per_s = 2000.0;
  ForceMapping fm(p);
  fm.map(wrench(Vec3(3.0, 0, 0)), Quat::Identity(), 0.0);
  const Vec3 a = fm.map(wrench(Vec3(0, 3.0, 0)), Quat::Identity(), kNaN);
  CHECK(a.allFinite());
  CHECK(a.norm() <= 3.3 + 1e-12);
  CHECK(fm.fadeToZero(kNaN).allFinite());
  CHECK(fm.last().allFinite());
  // Later calls with a good dt are rate limited from a finite state again.
  const Vec3 before = fm.last();
  const Vec3 after = fm.map(wrench(Vec3(0, 0, 3.0)), Quat::Identity(), 0.001);
  CHECK(after.allFinite());
  CHECK((after - before).norm() <= 2.0 + 1e-12);
}

TEST_CASE("stepToward reaches a near target and steps towards a far one by the bound") {
  const tele::Vec3 from(1, 0, 0);
  CHECK(tele::stepToward(from, tele::Vec3(1, 0.5, 0), 1.0) == tele::Vec3(1, 0.5, 0));
  CHECK(tele::stepToward(from, tele::Vec3(1, 0, 4), 1.0).isApprox(tele::Vec3(1, 0, 1)));
  CHECK(tele::stepToward(from, from, 0.0) == from);  // no step, no division by zero
}
