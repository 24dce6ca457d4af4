// The arm's trajectory law: arrival at endNs, smooth replanning, the same-target rule, and the
// property the master's predictor relies on: the same targets, times and durations give the same
// hand positions as the simulated arm.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "rt_guard.hpp"
#include "tele/arm/motion_planner.hpp"
#include "tele/core/clock.hpp"
#include "tele/sim/sim_arm.hpp"

namespace {

using tele::CommandResult;
using tele::MotionPlanner;
using tele::Pose;
using tele::Quat;
using tele::Vec3;

constexpr int64_t kStepNs = tele::kNsPerMs;  // 1 kHz control loop
constexpr double kPi = 3.14159265358979323846;

Pose homePose() {
  return tele::SimArm(tele::SimArmParams{}).homePose();
}

// `from` moved by d and turned by `angle_rad` about `axis` (hand frame).
Pose moved(const Pose& from, const Vec3& d, double angle_rad = 0.0,
           const Vec3& axis = Vec3::UnitX()) {
  Pose X = from;
  X.p += d;
  X.q = (from.q * Quat(Eigen::AngleAxisd(angle_rad, axis.normalized()))).normalized();
  return X;
}

}  // namespace

TEST_CASE("motion planner: at rest until planned") {
  const Pose home = homePose();
  MotionPlanner planner(home);
  CHECK(!planner.active());
  CHECK(planner.startNs() == 0);
  CHECK(planner.durationS() == 0.0);
  const MotionPlanner::Sample s = planner.evaluate(123 * kStepNs);
  CHECK(s.done);
  CHECK((s.X.p - home.p).norm() == 0.0);
  CHECK(s.X.q.angularDistance(home.q) == 0.0);
  CHECK(s.v.norm() == 0.0);
  CHECK(s.w_body.norm() == 0.0);
}

TEST_CASE("motion planner: reaches the target exactly at endNs, at rest") {
  const Pose home = homePose();
  const Pose target = moved(home, Vec3(0.03, -0.08, -0.05), 0.4, Vec3(1.0, 2.0, -0.5));
  for (const double T : {0.02, 0.4578, 1.234567891, 3.0}) {
    CAPTURE(T);
    MotionPlanner planner(home);
    const int64_t t0 = 1'234'567'891;
    planner.plan(target, t0, T);
    CHECK(planner.active());
    CHECK(planner.startNs() == t0);
    CHECK(planner.durationS() == T);
    CHECK(std::abs(tele::nsToS(planner.endNs() - t0) - T) <= 1e-9);
    CHECK((planner.target().p - target.p).norm() == 0.0);

    // One ns before the end still moving (creeping in), at the end exactly there and at rest.
    const MotionPlanner::Sample before = planner.evaluate(planner.endNs() - 1);
    CHECK(!before.done);
    CHECK((before.X.p - target.p).norm() < 1e-12);
    CHECK(before.v.norm() < 1e-6);
    const MotionPlanner::Sample end = planner.evaluate(planner.endNs());
    CHECK(end.done);
    CHECK((end.X.p - target.p).norm() == 0.0);
    CHECK(end.X.q.angularDistance(target.q) == 0.0);
    CHECK(end.v.norm() == 0.0);
    CHECK(end.a.norm() == 0.0);
    CHECK(end.w_body.norm() == 0.0);
    CHECK(end.dw_body.norm() == 0.0);
    CHECK(planner.evaluate(planner.endNs() + tele::kNsPerS).done);
    // Half way in time the quintic is half way along the straight line.
    const MotionPlanner::Sample mid = planner.evaluate(t0 + tele::sToNs(T / 2.0));
    CHECK(!mid.done);
    CHECK((mid.X.p - 0.5 * (home.p + target.p)).norm() < 1e-6);
    CHECK(mid.v.normalized().dot((target.p - home.p).normalized()) == doctest::Approx(1.0));
    // Before its start the plan is at its start.
    CHECK((planner.evaluate(t0 - tele::kNsPerS).X.p - home.p).norm() < 1e-15);
    // Still active after the end; a reset ends that and keeps the latest plan's figures.
    CHECK(planner.active());
    planner.reset(target);
    CHECK(!planner.active());
    CHECK(planner.startNs() == t0);
    CHECK(planner.durationS() == T);
  }
}

TEST_CASE("motion planner: a replan keeps position, velocity and rates continuous") {
  const Pose home = homePose();
  const Pose first = moved(home, Vec3(0.0, 0.10, -0.05), 0.3, Vec3::UnitY());
  const Pose second = moved(home, Vec3(-0.05, -0.05, -0.15), -0.5, Vec3(0.2, 1.0, 0.3));
  MotionPlanner planner(home);
  planner.plan(first, 0, 2.0);
  const int64_t t_r = 700 * kStepNs;
  const MotionPlanner::Sample s0 = planner.evaluate(t_r);
  REQUIRE(!s0.done);
  REQUIRE(s0.v.norm() > 0.01);
  REQUIRE(s0.w_body.norm() > 0.05);
  planner.plan(second, t_r, 1.5);
  CHECK(planner.startNs() == t_r);
  CHECK(planner.durationS() == 1.5);
  // At the replan instant the new plan starts from the state of the old one.
  const MotionPlanner::Sample s1 = planner.evaluate(t_r);
  CHECK((s1.X.p - s0.X.p).norm() < 1e-15);
  CHECK((s1.v - s0.v).norm() < 1e-15);
  CHECK((s1.a - s0.a).norm() < 1e-12);
  CHECK(s1.X.q.angularDistance(s0.X.q) < 1e-12);
  CHECK((s1.w_body - s0.w_body).norm() < 1e-12);
  CHECK((s1.dw_body - s0.dw_body).norm() < 1e-12);
  // And over the following steps the motion changes by no more than the acceleration allows.
  MotionPlanner::Sample prev = s1;
  double max_dv = 0.0, max_dw = 0.0;
  for (int64_t t = t_r + kStepNs; t <= planner.endNs(); t += kStepNs) {
    const MotionPlanner::Sample s = planner.evaluate(t);
    max_dv = std::max(max_dv, (s.v - prev.v).norm());
    max_dw = std::max(max_dw, (s.w_body - prev.w_body).norm());
    prev = s;
  }
  CHECK(max_dv < 1e-3);  // < 1 m/s^2 at 1 ms steps
  CHECK(max_dw < 5e-3);  // < 5 rad/s^2
  const MotionPlanner::Sample end = planner.evaluate(planner.endNs());
  CHECK(end.done);
  CHECK((end.X.p - second.p).norm() == 0.0);
  CHECK(end.X.q.angularDistance(second.q) == 0.0);
}

TEST_CASE("motion planner: the same-target rule is 0.05 mm and 0.05 deg") {
  const Pose home = homePose();
  CHECK(MotionPlanner::sameTarget(home, home));
  CHECK(MotionPlanner::sameTarget(home, moved(home, Vec3(0.04e-3, 0.0, 0.0))));
  CHECK(MotionPlanner::sameTarget(moved(home, Vec3(0.0, 0.0, -0.049e-3)), home));
  CHECK(!MotionPlanner::sameTarget(home, moved(home, Vec3(0.0, 0.06e-3, 0.0))));
  CHECK(!MotionPlanner::sameTarget(home, moved(home, Vec3(0.03e-3, 0.03e-3, 0.03e-3))));
  const double deg = kPi / 180.0;
  CHECK(MotionPlanner::sameTarget(home, moved(home, Vec3::Zero(), 0.04 * deg, Vec3::UnitZ())));
  CHECK(!MotionPlanner::sameTarget(home, moved(home, Vec3::Zero(), 0.06 * deg, Vec3::UnitZ())));
  // Both must hold: a small move with a larger turn is a new target, and the other way round.
  CHECK(!MotionPlanner::sameTarget(home, moved(home, Vec3(0.01e-3, 0.0, 0.0), 0.1 * deg)));
  CHECK(!MotionPlanner::sameTarget(home, moved(home, Vec3(0.1e-3, 0.0, 0.0), 0.01 * deg)));
}

TEST_CASE("motion planner: fed the arm's targets, times and durations, it follows the arm") {
  tele::SimArmParams params;
  params.motion_noise_s = 0.05;  // the durations differ from Fro(L): the planner takes the arm's
  params.seed = 5;
  tele::SimArm arm(params);
  const Pose home = arm.homePose();
  MotionPlanner planner(home);
  double max_err_m = 0.0, max_err_rad = 0.0;
  int accepted = 0, from_rest = 0;
  uint64_t last_id = 0;
  for (int64_t k = 0; k <= 16000; ++k) {
    const int64_t t = k * kStepNs;
    // Streamed targets along an arc for 3 s, then step targets every 2.5 s with pauses.
    Pose target = home;
    if (k <= 3000) {
      const double s = tele::nsToS(t);
      target =
          moved(home, Vec3(0.06 * (std::cos(s / 2.0) - 1.0), 0.06 * std::sin(s / 2.0), -0.01 * s),
                0.1 * s, Vec3::UnitZ());
    } else {
      const int64_t n = (k - 3000) / 2500;
      target = moved(
          home, Vec3(0.02 * static_cast<double>(n % 3), -0.03 * static_cast<double>(n % 2), -0.04),
          0.2 * static_cast<double>(n % 2), Vec3::UnitY());
    }
    // The arm decides whether this is a new target; the planner applies the same rule.
    const bool same = MotionPlanner::sameTarget(target, planner.target());
    const CommandResult r = arm.commandHandPose(target, t);
    REQUIRE((r == CommandResult::kAccepted || r == CommandResult::kUnchanged));
    CHECK(same == (r == CommandResult::kUnchanged));
    if (r == CommandResult::kAccepted) {
      planner.plan(target, t, arm.plannedDurationS());
      ++accepted;
      if (arm.state().motion_id != last_id) ++from_rest;
      last_id = arm.state().motion_id;
    }
    arm.update(t);
    // The arm comes to rest when its plan ends; the planner is done at the same instant.
    const MotionPlanner::Sample s = planner.evaluate(t);
    CHECK(s.done == !arm.state().moving);
    max_err_m = std::max(max_err_m, (s.X.p - arm.state().X_base_hand.p).norm());
    max_err_rad = std::max(max_err_rad, s.X.q.angularDistance(arm.state().X_base_hand.q));
  }
  CHECK(accepted > 1000);
  CHECK(from_rest >= 5);
  CHECK(arm.ikFailures() == 0);
  // The arm's hand comes from IK and forward kinematics of the same plan: equal to rounding.
  CHECK(max_err_m < 1e-9);
  CHECK(max_err_rad < 1e-9);
}

TEST_CASE("motion planner: plan, evaluate and reset do not allocate" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  const Pose home = homePose();
  MotionPlanner planner(home);
  tele::test::rtGuardReset();
  {
    tele::test::RtSection rt;
    for (int64_t k = 0; k < 200; ++k) {
      if (k % 20 == 0)
        planner.plan(moved(home, Vec3(0.0, 0.001 * static_cast<double>(k), 0.0)), k * kStepNs, 0.5);
      (void)planner.evaluate(k * kStepNs);
      (void)MotionPlanner::sameTarget(home, planner.target());
    }
    planner.reset(home);
  }
  CHECK(tele::test::rtGuardCounts().total() == 0);
}
