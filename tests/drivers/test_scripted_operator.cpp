// The scripted operator, and the simulated slave side driven by it at 1 kHz in simulated time.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/teleop_mapping.hpp"
#include "tele/drivers/scripted_operator.hpp"
#include "tele/drivers/sim_arm.hpp"
#include "tele/drivers/sim_fts.hpp"

namespace {

using tele::Pose;
using tele::ScriptedOperator;
using tele::ScriptedOperatorParams;
using tele::Vec3;
using Phase = ScriptedOperator::Phase;

constexpr double kTipRadius_m = 0.01;
// The stylus excursion bound: the script spans the arm's home (0.15 m above the table) down to
// the table and across to the box, so at scale 1 the stylus moves up to ~0.2 m from its start;
// it shrinks with scale.
constexpr double kStylusBoundAtScale1_m = 0.24;

ScriptedOperatorParams paramsAt(const Pose& home, uint64_t seed = 1) {
  ScriptedOperatorParams p;
  p.seed = seed;
  p.X_base_hand_home = home;
  return p;
}

Pose homePose() {
  return tele::SimArm(tele::SimArmParams{}).homePose();
}

}  // namespace

TEST_CASE("scripted operator: first read is the device origin, then the script") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperator op(paramsAt(home), cell);
  const int64_t t0 = 5 * tele::kNsPerS;  // any clock: the script starts at the first read
  const tele::HapticSample s0 = op.read(t0);
  CHECK(s0.X_device_stylus.p.norm() == 0.0);
  CHECK(s0.X_device_stylus.q.angularDistance(tele::Quat::Identity()) == 0.0);
  CHECK(s0.buttons == 0u);
  CHECK(op.maxForceN() == doctest::Approx(3.3));
  for (const double t : {0.3, 2.0, 7.5, 12.0, 21.0}) {
    const tele::HapticSample s = op.read(t0 + tele::sToNs(t));
    const Pose X = op.scriptedHandPose(t);
    // The hand target the master computes is home + scale * stylus.
    CHECK((home.p + s.X_device_stylus.p - X.p).norm() < 1e-12);
    CHECK(X.q.angularDistance(home.q) < 1e-12);
    CHECK(s.X_device_stylus.q.angularDistance(tele::Quat::Identity()) == 0.0);
    CHECK(s.buttons == 0u);
  }
}

TEST_CASE("scripted operator: deterministic from the seed") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperator a(paramsAt(home, 7), cell), b(paramsAt(home, 7), cell),
      c(paramsAt(home, 8), cell);
  CHECK(a.cycleDurationS() == b.cycleDurationS());
  CHECK(a.cycleDurationS() != c.cycleDurationS());
  double max_ab = 0.0, max_ac = 0.0;
  for (int64_t k = 0; k < 30000; k += 7) {
    const int64_t now = k * tele::kNsPerMs;
    const Vec3 pa = a.read(now).X_device_stylus.p;
    max_ab = std::max(max_ab, (pa - b.read(now).X_device_stylus.p).norm());
    max_ac = std::max(max_ac, (pa - c.read(now).X_device_stylus.p).norm());
  }
  CHECK(max_ab == 0.0);
  CHECK(max_ac > 0.002);
}

TEST_CASE("scripted operator: passes through every phase in order, then is done") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    ScriptedOperatorParams p = paramsAt(home, seed);
    p.repeat = false;
    ScriptedOperator op(p, cell);
    const double cycle = op.cycleDurationS();
    CAPTURE(seed);
    CHECK(cycle > 20.0);
    CHECK(cycle < 33.0);
    std::vector<Phase> seen;
    for (double t = 0.0; t < cycle + 2.0; t += 0.01) {
      const Phase ph = op.phaseAt(t);
      if (seen.empty() || seen.back() != ph) seen.push_back(ph);
    }
    const std::vector<Phase> expected = {Phase::kApproach, Phase::kTouch, Phase::kPress,
                                         Phase::kLift,     Phase::kCarry, Phase::kPlace,
                                         Phase::kRetreat,  Phase::kDone};
    CHECK(seen == expected);
    // Done: back at home, the stylus at the origin.
    const Pose X_end = op.scriptedHandPose(cycle + 1.0);
    CHECK((X_end.p - home.p).norm() == 0.0);
    (void)op.read(0);
    CHECK(op.read(tele::sToNs(cycle + 5.0)).X_device_stylus.p.norm() == 0.0);
  }
  // Repeating: the phases start over after a cycle.
  ScriptedOperator rep(paramsAt(home), cell);
  CHECK(rep.phaseAt(rep.cycleDurationS() + 0.1) == Phase::kApproach);
  CHECK((rep.scriptedHandPose(rep.cycleDurationS() + 3.0).p - rep.scriptedHandPose(3.0).p).norm() <
        1e-3);
  CHECK(std::string(ScriptedOperator::phaseName(Phase::kPress)) == "press");
  CHECK(std::string(ScriptedOperator::phaseName(Phase::kDone)) == "done");
}

TEST_CASE("scripted operator: touch, press and place heights") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperatorParams p = paramsAt(home, 3);
  ScriptedOperator op(p, cell);
  const double slack = 2.0 * p.tremor_m + 1e-6;
  double min_press = 1.0, min_touch = 1.0, min_place = 1.0, min_other = 1.0;
  Vec3 at_place = Vec3::Zero();
  for (double t = 0.0; t < op.cycleDurationS(); t += 0.005) {
    const Vec3 x = op.scriptedHandPose(t).p;
    switch (op.phaseAt(t)) {
      case Phase::kPress: min_press = std::min(min_press, x.z()); break;
      case Phase::kTouch: min_touch = std::min(min_touch, x.z()); break;
      case Phase::kPlace:
        if (x.z() < min_place) at_place = x;
        min_place = std::min(min_place, x.z());
        break;
      default: min_other = std::min(min_other, x.z());
    }
  }
  // Touch: the tip sphere reaches the table. Press: press_depth_m below it (into the table).
  CHECK(std::abs(min_touch - kTipRadius_m) < slack);
  CHECK(min_press < kTipRadius_m - p.press_depth_m + slack);
  CHECK(min_press > kTipRadius_m - p.press_depth_m - slack);
  // Place: on the box top (z = 0.06), slightly pressed, within the box's footprint.
  CHECK(min_place < 0.06 + kTipRadius_m);
  CHECK(min_place > 0.06 + kTipRadius_m - 0.004);
  CHECK(std::abs(at_place.x() - 0.45) < 0.04);
  CHECK(std::abs(at_place.y() + 0.15) < 0.04);
  // Every other phase stays clear of the table (lift and retreat start from the surfaces).
  CHECK(min_other > 0.0);
}

TEST_CASE("scripted operator: stays within a plausible device workspace") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  for (const double scale : {1.0, 3.0}) {
    CAPTURE(scale);
    ScriptedOperatorParams p = paramsAt(home, 2);
    p.position_scale = scale;
    ScriptedOperator op(p, cell);
    double max_norm = 0.0;
    for (int64_t k = 0; k < 35000; k += 3) {
      max_norm = std::max(max_norm, op.read(k * tele::kNsPerMs).X_device_stylus.p.norm());
    }
    // At the default scale 3 the stylus stays within 8 cm of where it started: inside a
    // Touch-class device's workspace.
    CHECK(max_norm < kStylusBoundAtScale1_m / scale);
    CHECK(max_norm > 0.1 / scale);  // and it does use the workspace
  }
}

TEST_CASE("scripted operator: time scale, seeded jitter and tremor") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperatorParams p = paramsAt(home, 4);
  p.tremor_m = 0.0;
  ScriptedOperator calm(p, cell);
  p.time_scale = 2.0;
  ScriptedOperator slow(p, cell);
  CHECK(std::abs(slow.cycleDurationS() - 2.0 * calm.cycleDurationS()) < 1e-12);
  CHECK((slow.scriptedHandPose(14.0).p - calm.scriptedHandPose(7.0).p).norm() < 1e-12);
  // Tremor: bounded by tremor_m per axis, present, zero at the start.
  p.time_scale = 1.0;
  p.tremor_m = 0.0002;
  ScriptedOperator shaky(p, cell);
  double max_dev = 0.0;
  for (double t = 0.0; t < 25.0; t += 0.001) {
    const Vec3 dev = shaky.scriptedHandPose(t).p - calm.scriptedHandPose(t).p;
    CHECK(dev.cwiseAbs().maxCoeff() <= p.tremor_m + 1e-12);
    max_dev = std::max(max_dev, dev.norm());
  }
  CHECK(max_dev > 0.5 * p.tremor_m);
  CHECK((shaky.scriptedHandPose(0.0).p - home.p).norm() == 0.0);
  // Durations vary ±10 % with the seed, the nominal cycle being 29.8 s.
  for (uint64_t seed = 1; seed < 20; ++seed) {
    ScriptedOperator op(paramsAt(home, seed), cell);
    CHECK(op.cycleDurationS() > 29.8 * 0.9);
    CHECK(op.cycleDurationS() < 29.8 * 1.1);
  }
}

TEST_CASE("scripted operator: keeps the forces written to it") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  ScriptedOperator op(paramsAt(homePose()), cell);
  CHECK(op.lastForce().norm() == 0.0);
  CHECK(op.peakForceN() == 0.0);
  op.writeForce(Vec3(0.0, 0.0, 2.0), 1);
  op.writeForce(Vec3(0.3, -0.4, 0.0), 2);
  CHECK((op.lastForce() - Vec3(0.3, -0.4, 0.0)).norm() == 0.0);
  CHECK(op.peakForceN() == doctest::Approx(2.0));
  op.writeForce(Vec3(3.0, 0.0, 4.0), 3);
  CHECK(op.peakForceN() == doctest::Approx(5.0));
}

TEST_CASE("scripted operator drives the simulated arm into contact during the press") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimArm arm(tele::SimArmParams{});
  tele::SimFts fts(arm, cell, tele::SimFtsParams{});
  ScriptedOperatorParams p = paramsAt(arm.homePose(), 1);
  p.repeat = false;
  ScriptedOperator op(p, cell);
  tele::TeleopMapping mapping(tele::TeleopParams{}, arm.homePose());

  double max_fz_press = 0.0, max_fz_place = 0.0, max_fz_early = 0.0;
  int refused = 0;
  const double end_s = op.cycleDurationS() + 5.0;
  for (int64_t k = 0; tele::nsToS(k * tele::kNsPerMs) < end_s; ++k) {
    // One 1 kHz tick in simulated time: stylus -> mapping -> arm -> sensor -> stylus force.
    const int64_t now = k * tele::kNsPerMs;
    const tele::HapticSample s = op.read(now);
    const Pose target = mapping.update(s.X_device_stylus, s.buttons);
    CHECK((target.p - (p.X_base_hand_home.p + s.X_device_stylus.p)).norm() < 1e-12);
    const tele::CommandResult r = arm.commandHandPose(target, now);
    if (r == tele::CommandResult::kUnreachable || r == tele::CommandResult::kInvalid) ++refused;
    arm.update(now);
    const tele::FtReading f = fts.sample(now);
    const Vec3 f_base = arm.state().X_base_sensor.q * f.w_sensor.force_N;
    op.writeForce(f_base, now);
    const double t = tele::nsToS(now);
    const Phase ph = op.phaseAt(t);
    if (ph == Phase::kPress) max_fz_press = std::max(max_fz_press, f_base.z());
    if (ph == Phase::kPlace) max_fz_place = std::max(max_fz_place, f_base.z());
    if (t < 4.0) max_fz_early = std::max(max_fz_early, f_base.z());
  }
  CHECK(refused == 0);
  CHECK(arm.ikFailures() == 0);
  CHECK(max_fz_early < 0.2);             // free space: noise only
  CHECK(max_fz_press > 1.0);             // the press reaches into the table
  CHECK(max_fz_press < 3000.0 * 0.006);  // about k * press_depth
  CHECK(max_fz_place > 1.0);             // and the place onto the box top
  CHECK(op.peakForceN() > 1.0);
  // Back home at rest after the cycle.
  CHECK((arm.state().X_base_hand.p - arm.homePose().p).norm() < 1e-3);
}
