// The simulated arm: motion-time model, smooth replanning, refusal of bad targets, noise.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/sim/sim_arm.hpp"

namespace {

using tele::CommandResult;
using tele::Pose;
using tele::SimArm;
using tele::SimArmParams;
using tele::Vec3;

constexpr int64_t kStepNs = tele::kNsPerMs;  // 1 kHz control loop
constexpr double kPi = 3.14159265358979323846;

Pose offsetFromHome(const SimArm& arm, const Vec3& d) {
  Pose X = arm.homePose();
  X.p += d;
  return X;
}

// Steps the arm from `t_ns` until it stops (or `max_s` elapse); returns the stop time.
int64_t runUntilRest(SimArm& arm, int64_t t_ns, double max_s = 30.0) {
  const int64_t end_ns = t_ns + tele::sToNs(max_s);
  while (arm.state().moving && t_ns < end_ns) {
    t_ns += kStepNs;
    arm.update(t_ns);
  }
  return t_ns;
}

}  // namespace

TEST_CASE("sim arm: starts at home, at rest") {
  SimArm arm(SimArmParams{});
  const auto& s = arm.state();
  CHECK(s.q == tele::ArmGeometry{}.q_home);
  CHECK(!s.moving);
  CHECK(s.motion_id == 0);
  CHECK(s.v_hand_base.norm() == 0.0);
  CHECK((s.X_base_hand.p - arm.homePose().p).norm() < 1e-12);
  CHECK(s.X_base_hand.q.angularDistance(arm.homePose().q) < 1e-12);
  CHECK((s.X_base_sensor.p - arm.kinematics().sensorPose(s.q).p).norm() < 1e-12);
  arm.update(5 * kStepNs);
  CHECK(!arm.state().moving);
}

TEST_CASE("sim arm: a motion of L mm from rest takes Fro(L)") {
  for (const double L_mm : {5.0, 20.0, 50.0, 120.0, 250.0}) {
    CAPTURE(L_mm);
    SimArm arm(SimArmParams{});
    const Pose target = offsetFromHome(arm, Vec3(-0.6, 0.0, -0.8).normalized() * (L_mm * 1e-3));
    const int64_t t0_ns = 10 * kStepNs;
    arm.update(t0_ns);
    REQUIRE(arm.commandHandPose(target, t0_ns) == CommandResult::kAccepted);
    CHECK(arm.state().moving);
    CHECK(arm.state().motion_id == 1);
    const double expected_s = arm.modelDurationS(L_mm);
    CHECK(std::abs(expected_s - (0.022765 * L_mm + 0.457812)) < 1e-12);
    CHECK(std::abs(arm.plannedDurationS() - expected_s) < 1e-12);
    const int64_t t_done_ns = runUntilRest(arm, t0_ns);
    const double took_s = tele::nsToS(t_done_ns - t0_ns);
    CHECK(took_s >= expected_s - 1e-9);
    CHECK(took_s <= expected_s + 2e-3);  // within two control steps
    CHECK((arm.state().X_base_hand.p - target.p).norm() < 1e-9);
    CHECK(arm.state().X_base_hand.q.angularDistance(target.q) < 1e-9);
    CHECK(arm.state().v_hand_base.norm() == 0.0);
    CHECK(arm.ikFailures() == 0);
  }
}

TEST_CASE("sim arm: the path is a straight quintic with continuous velocity") {
  SimArm arm(SimArmParams{});
  const Pose home = arm.homePose();
  const Pose target = offsetFromHome(arm, Vec3(0.0, 0.08, -0.06));  // 100 mm
  REQUIRE(arm.commandHandPose(target, 0) == CommandResult::kAccepted);
  const double T = arm.plannedDurationS();
  // Half way in time the quintic is half way in space, at its peak speed 15/8 L/T.
  const int64_t half_ns = tele::sToNs(T / 2.0);
  for (int64_t t = kStepNs; t < half_ns; t += kStepNs) arm.update(t);
  arm.update(half_ns);
  const Vec3 mid = 0.5 * (home.p + target.p);
  CHECK((arm.state().X_base_hand.p - mid).norm() < 1e-9);
  CHECK(std::abs(arm.state().v_hand_base.norm() - 15.0 / 8.0 * 0.1 / T) < 1e-9);
  // Straight line: the velocity points at the target.
  CHECK(arm.state().v_hand_base.normalized().dot((target.p - home.p).normalized()) ==
        doctest::Approx(1.0));
}

TEST_CASE("sim arm: a new target mid-motion replans without a position or velocity jump") {
  SimArm arm(SimArmParams{});
  const Pose first = offsetFromHome(arm, Vec3(0.0, 0.10, -0.05));
  const Pose second = offsetFromHome(arm, Vec3(-0.05, -0.05, -0.15));
  REQUIRE(arm.commandHandPose(first, 0) == CommandResult::kAccepted);
  Vec3 p_prev = arm.state().X_base_hand.p, v_prev = arm.state().v_hand_base;
  double max_dv = 0.0, max_dp = 0.0, dv_at_replan = 0.0, dp_at_replan = 0.0;
  const int64_t replan_ns = 700 * kStepNs;
  int64_t t = 0;
  while (t < 10 * tele::kNsPerS) {
    t += kStepNs;
    arm.update(t);
    if (t == replan_ns) {
      REQUIRE(arm.state().moving);
      REQUIRE(arm.commandHandPose(second, t) == CommandResult::kAccepted);
      CHECK(arm.state().motion_id == 1);  // a replan, not a new motion from rest
      const double L_mm = (second.p - arm.state().X_base_hand.p).norm() * 1e3;
      CHECK(std::abs(arm.plannedDurationS() - arm.modelDurationS(L_mm)) < 1e-9);
    }
    const double dv = (arm.state().v_hand_base - v_prev).norm();
    const double dp = (arm.state().X_base_hand.p - p_prev).norm();
    if (t == replan_ns + kStepNs) {  // the first step on the new plan
      dv_at_replan = dv;
      dp_at_replan = dp;
    }
    max_dv = std::max(max_dv, dv);
    max_dp = std::max(max_dp, dp);
    p_prev = arm.state().X_base_hand.p;
    v_prev = arm.state().v_hand_base;
    if (!arm.state().moving) break;
  }
  CHECK(!arm.state().moving);
  CHECK((arm.state().X_base_hand.p - second.p).norm() < 1e-9);
  // 1 ms steps: a speed change of 0.2 mm/s per step is 0.2 m/s^2; the moving arm runs at ~5 cm/s.
  CHECK(max_dv < 2e-4);
  CHECK(dv_at_replan < 2e-4);
  CHECK(max_dp < 1e-4);  // < 0.1 m/s
  CHECK(dp_at_replan < 1e-4);
  CHECK(v_prev.norm() == 0.0);
}

TEST_CASE("sim arm: streamed 1 kHz targets give a smooth path") {
  SimArm arm(SimArmParams{});
  const Pose home = arm.homePose();
  Vec3 v_prev = Vec3::Zero();
  double max_dv = 0.0;
  int accepted = 0, unchanged = 0;
  // A target sliding at 30 mm/s along a circle's arc for 3 s, then still.
  for (int64_t k = 1; k <= 6000; ++k) {
    const int64_t t = k * kStepNs;
    const double s = std::min(3.0, tele::nsToS(t));
    Pose target = home;
    target.p += Vec3(0.06 * (std::cos(s / 2.0) - 1.0), 0.06 * std::sin(s / 2.0), -0.01 * s);
    const CommandResult r = arm.commandHandPose(target, t);
    REQUIRE((r == CommandResult::kAccepted || r == CommandResult::kUnchanged));
    (r == CommandResult::kAccepted ? accepted : unchanged)++;
    arm.update(t);
    max_dv = std::max(max_dv, (arm.state().v_hand_base - v_prev).norm());
    v_prev = arm.state().v_hand_base;
  }
  CHECK(accepted > 1000);
  CHECK(unchanged > 2000);  // the target stopped: no replanning
  CHECK(max_dv < 1e-4);
  CHECK(arm.state().motion_id == 1);
  CHECK(arm.ikFailures() == 0);
}

TEST_CASE("sim arm: near-identical targets are unchanged and do not replan") {
  SimArm arm(SimArmParams{});
  const Pose home = arm.homePose();
  CHECK(arm.commandHandPose(home, 0) == CommandResult::kUnchanged);
  CHECK(arm.commandHandPose(offsetFromHome(arm, Vec3(0.04e-3, 0.0, 0.0)), 0) ==
        CommandResult::kUnchanged);
  Pose rotated = home;
  rotated.q = home.q * tele::Quat(Eigen::AngleAxisd(0.04 * kPi / 180.0, Vec3::UnitX()));
  CHECK(arm.commandHandPose(rotated, 0) == CommandResult::kUnchanged);
  CHECK(!arm.state().moving);
  CHECK(arm.state().motion_id == 0);
  // Beyond the tolerances: a new motion.
  rotated.q = home.q * tele::Quat(Eigen::AngleAxisd(0.1 * kPi / 180.0, Vec3::UnitX()));
  CHECK(arm.commandHandPose(rotated, 0) == CommandResult::kAccepted);
  CHECK(std::abs(arm.plannedDurationS() - arm.modelDurationS(0.0)) < 1e-12);
  // An orientation-only motion takes Fro(0) and converges.
  int64_t t = runUntilRest(arm, 0);
  CHECK(tele::nsToS(t) >= arm.modelDurationS(0.0));
  CHECK(tele::nsToS(t) <= arm.modelDurationS(0.0) + 2e-3);
  CHECK(arm.state().X_base_hand.q.angularDistance(rotated.q) < 1e-9);
  CHECK((arm.state().X_base_hand.p - home.p).norm() < 1e-9);
  const Pose moved = offsetFromHome(arm, Vec3(0.0, 0.0, -0.02));
  REQUIRE(arm.commandHandPose(moved, t) == CommandResult::kAccepted);
  const double T = arm.plannedDurationS();
  // Re-sending the same target mid-motion keeps the plan.
  t += 100 * kStepNs;
  arm.update(t);
  CHECK(arm.commandHandPose(moved, t) == CommandResult::kUnchanged);
  CHECK(arm.plannedDurationS() == T);
  runUntilRest(arm, t);
  CHECK(arm.state().motion_id == 2);
  CHECK((arm.state().X_base_hand.p - moved.p).norm() < 1e-9);
}

TEST_CASE("sim arm: unreachable and invalid targets leave the arm untouched") {
  SimArm arm(SimArmParams{});
  const auto before = arm.state();
  Pose far = arm.homePose();
  far.p = Vec3(2.0, 0.0, 0.3);
  CHECK(arm.commandHandPose(far, 0) == CommandResult::kUnreachable);
  Pose nan_pose = arm.homePose();
  nan_pose.p.y() = std::nan("");
  CHECK(arm.commandHandPose(nan_pose, 0) == CommandResult::kInvalid);
  Pose inf_q = arm.homePose();
  inf_q.q.w() = INFINITY;
  CHECK(arm.commandHandPose(inf_q, 0) == CommandResult::kInvalid);
  Pose not_unit = offsetFromHome(arm, Vec3(0.0, 0.0, -0.05));
  not_unit.q.coeffs() *= 1.01;
  CHECK(arm.commandHandPose(not_unit, 0) == CommandResult::kInvalid);
  for (int64_t t = kStepNs; t < 100 * kStepNs; t += kStepNs) arm.update(t);
  CHECK(arm.state().q == before.q);
  CHECK(!arm.state().moving);
  CHECK(arm.state().motion_id == 0);

  // Slightly non-unit (within 1e-3) is accepted and normalised.
  Pose almost_unit = not_unit;
  almost_unit.q.coeffs() *= 1.0005 / 1.01;
  REQUIRE(arm.commandHandPose(almost_unit, 100 * kStepNs) == CommandResult::kAccepted);
  const double T = arm.plannedDurationS();
  // Mid-motion, a refused target does not disturb the motion in progress.
  arm.update(300 * kStepNs);
  CHECK(arm.commandHandPose(far, 300 * kStepNs) == CommandResult::kUnreachable);
  CHECK(arm.commandHandPose(nan_pose, 300 * kStepNs) == CommandResult::kInvalid);
  CHECK(arm.plannedDurationS() == T);
  runUntilRest(arm, 300 * kStepNs);
  CHECK((arm.state().X_base_hand.p - not_unit.p).norm() < 1e-9);
}

TEST_CASE("sim arm: hold stops where the arm is") {
  SimArm arm(SimArmParams{});
  REQUIRE(arm.commandHandPose(offsetFromHome(arm, Vec3(0.0, 0.1, 0.0)), 0) ==
          CommandResult::kAccepted);
  for (int64_t t = kStepNs; t <= 500 * kStepNs; t += kStepNs) arm.update(t);
  const Vec3 p_before = arm.state().X_base_hand.p;
  REQUIRE(arm.state().v_hand_base.norm() > 0.01);
  arm.hold(501 * kStepNs);
  CHECK(!arm.state().moving);
  CHECK(arm.state().v_hand_base.norm() == 0.0);
  const Vec3 p_held = arm.state().X_base_hand.p;
  CHECK((p_held - p_before).norm() < 1e-4);  // one more step along the path
  for (int64_t t = 502 * kStepNs; t < 2000 * kStepNs; t += kStepNs) arm.update(t);
  CHECK((arm.state().X_base_hand.p - p_held).norm() == 0.0);
  // The held pose is the new target: re-sending it is unchanged, a new one starts motion 2.
  Pose held;
  held.p = p_held;
  held.q = arm.state().X_base_hand.q;
  CHECK(arm.commandHandPose(held, 2000 * kStepNs) == CommandResult::kUnchanged);
  CHECK(arm.commandHandPose(offsetFromHome(arm, Vec3::Zero()), 2000 * kStepNs) ==
        CommandResult::kAccepted);
  CHECK(arm.state().motion_id == 2);
}

TEST_CASE("sim arm: motion-time noise has the configured statistics, drawn once per motion") {
  SimArmParams params;
  params.motion_noise_s = 0.05;
  params.seed = 11;
  SimArm arm(params);
  const Pose a = offsetFromHome(arm, Vec3(0.0, 0.0, -0.05));
  const Pose b = offsetFromHome(arm, Vec3(0.0, 0.03, -0.05));
  std::vector<double> noise;
  int64_t t = 0;
  for (int n = 0; n < 4000; ++n) {
    const Pose& target = n % 2 == 0 ? a : b;
    const Vec3 p_from = arm.state().X_base_hand.p;
    t += kStepNs;
    REQUIRE(arm.commandHandPose(target, t) == CommandResult::kAccepted);
    const double L_mm = (target.p - p_from).norm() * 1e3;
    const double e = arm.plannedDurationS() - arm.modelDurationS(L_mm);
    noise.push_back(e);
    // Mid-motion replans keep this motion's noise.
    if (n % 100 == 0) {
      t += 200 * kStepNs;
      arm.update(t);
      const Vec3 p_now = arm.state().X_base_hand.p;
      const Pose other = n % 2 == 0 ? b : a;
      REQUIRE(arm.commandHandPose(other, t) == CommandResult::kAccepted);
      const double L2_mm = (other.p - p_now).norm() * 1e3;
      CHECK(std::abs(arm.plannedDurationS() - arm.modelDurationS(L2_mm) - e) < 1e-12);
    }
    // Stop at once: the next command is a new motion from rest, with a new draw.
    arm.hold(t);
    runUntilRest(arm, t);
  }
  CHECK(arm.state().motion_id == 4000);
  double sum = 0.0, sum2 = 0.0;
  for (double e : noise) sum += e;
  const double mean = sum / static_cast<double>(noise.size());
  for (double e : noise) sum2 += (e - mean) * (e - mean);
  const double sd = std::sqrt(sum2 / static_cast<double>(noise.size() - 1));
  CHECK(std::abs(mean) < 4.0 * 0.05 / std::sqrt(4000.0));
  CHECK(std::abs(sd / 0.05 - 1.0) < 0.05);  // sd of the sample sd: 1.1 % for n = 4000

  // Deterministic from the seed.
  SimArm again(params);
  t = 0;
  for (int n = 0; n < 10; ++n) {
    const Pose& target = n % 2 == 0 ? a : b;
    const Vec3 p_from = again.state().X_base_hand.p;
    t += kStepNs;
    REQUIRE(again.commandHandPose(target, t) == CommandResult::kAccepted);
    const double L_mm = (target.p - p_from).norm() * 1e3;
    CHECK(again.plannedDurationS() - again.modelDurationS(L_mm) == noise[static_cast<size_t>(n)]);
    again.hold(t);
  }
}

TEST_CASE("sim arm: a path leaving the workspace holds and counts an IK failure") {
  SimArm arm(SimArmParams{});
  // Hand pointing down, from one side of the base to the other: the straight line passes over
  // the base, where the elbow would have to fold beyond its limit.
  Pose a = arm.homePose();
  a.p = Vec3(0.25, 0.25, 0.15);
  Pose b = a;
  b.p = Vec3(-0.25, -0.25, 0.15);
  REQUIRE(arm.commandHandPose(a, 0) == CommandResult::kAccepted);
  int64_t t = runUntilRest(arm, 0);
  REQUIRE((arm.state().X_base_hand.p - a.p).norm() < 1e-9);
  REQUIRE(arm.commandHandPose(b, t) == CommandResult::kAccepted);
  t = runUntilRest(arm, t);
  CHECK(arm.ikFailures() >= 1);
  CHECK(!arm.state().moving);
  CHECK(arm.state().v_hand_base.norm() == 0.0);
  const Vec3 p_stop = arm.state().X_base_hand.p;
  CHECK((p_stop - a.p).norm() > 0.05);
  CHECK((p_stop - b.p).norm() > 0.05);
  CHECK(arm.kinematics().withinLimits(arm.state().q));
  // It stays there.
  for (int k = 0; k < 100; ++k) arm.update(t + k * kStepNs);
  CHECK((arm.state().X_base_hand.p - p_stop).norm() == 0.0);
}

TEST_CASE("sim arm: speed limits stretch the plan so the measured speeds keep within them") {
  // A long motion from rest: Fro(L) alone gives a peak of about 1.875 L / T.
  const Vec3 d = Vec3(-0.12, 0.15, 0.10);
  double free_peak_m_per_s = 0.0;
  double free_joint_rad_per_s = 0.0;
  {
    SimArm free(SimArmParams{});
    REQUIRE(free.commandHandPose(offsetFromHome(free, d), 0) == CommandResult::kAccepted);
    free_peak_m_per_s = free.plannedHandSpeed();
    free_joint_rad_per_s = free.plannedJointSpeed();
    CHECK(free.slowedPlans() == 0);
  }
  REQUIRE(free_peak_m_per_s > 0.05);
  REQUIRE(free_joint_rad_per_s > 0.05);
  struct Limits {
    double hand_m_per_s, joint_rad_per_s;
  };
  for (const Limits lim : {Limits{0.02, 0.0}, Limits{0.0, 0.05}, Limits{0.03, 0.04}}) {
    CAPTURE(lim.hand_m_per_s);
    CAPTURE(lim.joint_rad_per_s);
    SimArm arm(SimArmParams{});
    arm.setSpeedLimits(lim.hand_m_per_s, lim.joint_rad_per_s);
    REQUIRE(arm.commandHandPose(offsetFromHome(arm, d), 0) == CommandResult::kAccepted);
    CHECK(arm.slowedPlans() == 1);
    // Measured as the slave does: finite differences per 1 ms tick, and a replan mid-way.
    double hand = 0.0;
    double joint = 0.0;
    Vec3 p = arm.state().X_base_hand.p;
    tele::JointVector q = arm.state().q;
    int64_t t = 0;
    bool replanned = false;
    while (arm.state().moving && t < tele::sToNs(120.0)) {
      t += kStepNs;
      arm.update(t);
      hand = std::max(hand, (arm.state().X_base_hand.p - p).norm() / 1e-3);
      joint = std::max(joint, (arm.state().q - q).cwiseAbs().maxCoeff() / 1e-3);
      p = arm.state().X_base_hand.p;
      q = arm.state().q;
      if (!replanned && t >= tele::sToNs(1.0)) {
        REQUIRE(arm.commandHandPose(offsetFromHome(arm, d * 1.2), t) == CommandResult::kAccepted);
        replanned = true;
      }
    }
    CHECK_FALSE(arm.state().moving);
    CHECK((arm.state().X_base_hand.p - offsetFromHome(arm, d * 1.2).p).norm() < 1e-6);
    if (lim.hand_m_per_s > 0) CHECK(hand <= lim.hand_m_per_s);
    if (lim.joint_rad_per_s > 0) CHECK(joint <= lim.joint_rad_per_s);
    // The limit was what bound: the motion went close to it, not far below.
    if (lim.hand_m_per_s > 0 && lim.joint_rad_per_s == 0) CHECK(hand > 0.7 * lim.hand_m_per_s);
    if (lim.joint_rad_per_s > 0 && lim.hand_m_per_s == 0) {
      CHECK(joint > 0.7 * lim.joint_rad_per_s);
    }
  }
  // Limits above what the model asks change nothing.
  SimArm loose(SimArmParams{});
  loose.setSpeedLimits(10 * free_peak_m_per_s, 10 * free_joint_rad_per_s);
  REQUIRE(loose.commandHandPose(offsetFromHome(loose, d), 0) == CommandResult::kAccepted);
  CHECK(loose.slowedPlans() == 0);
  CHECK(loose.plannedDurationS() == doctest::Approx(loose.modelDurationS(d.norm() * 1e3)));
}
