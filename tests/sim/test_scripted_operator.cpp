// The scripted operator, and the simulated slave side driven by it at 1 kHz in simulated time.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "rt_guard.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/teleop_mapping.hpp"
#include "tele/drivers/operator_view.hpp"
#include "tele/sim/scripted_operator.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_fts.hpp"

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

namespace {

// A display for the operator to watch: the hand where the test puts it, busy or not, or blank.
struct FakeView final : tele::OperatorView {
  bool shown = true;
  bool busy = false;
  Vec3 p_hand_base = Vec3::Zero();
  bool look(Vec3& p, bool& b) const noexcept override {
    if (!shown) return false;
    p = p_hand_base;
    b = busy;
    return true;
  }
};

// A display that shows the operator's own hand target `lag_ms` late, as the VR arm of a slow
// system would: the test records the stylus each ms and moves the display's clock along.
struct LaggingView final : tele::OperatorView {
  const std::vector<Vec3>* p_hand_history = nullptr;  // one per ms since the first read
  size_t now_ms = 0;
  size_t lag_ms = 0;
  bool look(Vec3& p, bool& busy) const noexcept override {
    if (now_ms < lag_ms || now_ms - lag_ms >= p_hand_history->size()) return false;
    p = (*p_hand_history)[now_ms - lag_ms];
    busy = false;
    return true;
  }
};

ScriptedOperatorParams waitingParams(const Pose& home) {
  ScriptedOperatorParams p = paramsAt(home, 6);
  p.tremor_m = 0.0;  // the held stylus is then exactly still
  p.wait_for_arm = true;
  return p;
}

// The script time (ms) at which the operator leaves home for the first time, from a twin that
// does not wait.
int64_t firstDepartureMs(const ScriptedOperator& twin, const Pose& home) {
  int64_t k = 0;
  while ((twin.scriptedHandPose(tele::nsToS(k * tele::kNsPerMs)).p - home.p).norm() == 0.0) ++k;
  return k - 1;
}

}  // namespace

TEST_CASE("scripted operator: holds at a departure until the display shows the arm there") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  const ScriptedOperatorParams p = waitingParams(home);
  const ScriptedOperator twin(p, cell);
  ScriptedOperator op(p, cell);
  FakeView view;
  view.p_hand_base = home.p + Vec3(0.0, 0.0, 0.1);  // the displayed arm is far from home
  op.watch(&view);
  const int64_t t_leave_ms = firstDepartureMs(twin, home);
  REQUIRE(t_leave_ms > 300);
  const auto at_ms = [](int64_t k) { return k * tele::kNsPerMs; };

  // Up to the departure the script runs in real time; from there it holds at home.
  int64_t k = 0;
  for (; k <= 8000; ++k) {
    const Vec3 stylus = op.read(at_ms(k)).X_device_stylus.p;
    const double t = tele::nsToS(at_ms(k));
    if (k < t_leave_ms) {
      CHECK(op.waitedS() == 0.0);
      CHECK(op.scriptTimeS(at_ms(k)) == t);
    }
    REQUIRE(stylus.norm() == 0.0);
  }
  CHECK(op.waitedS() == doctest::Approx(8.0 - tele::nsToS(at_ms(t_leave_ms))).epsilon(1e-3));
  CHECK(op.scriptTimeS(at_ms(k)) < tele::nsToS(at_ms(t_leave_ms + 1)));
  CHECK(op.phaseAt(op.scriptTimeS(at_ms(k))) == Phase::kApproach);
  // The arm shown close enough (within arrive_tolerance_m) but busy: still held.
  view.p_hand_base = home.p + Vec3(0.002, 0.0, -0.001);
  view.busy = true;
  for (; k <= 9000; ++k) REQUIRE(op.read(at_ms(k)).X_device_stylus.p.norm() == 0.0);
  // Nothing displayed: held too.
  view.busy = false;
  view.shown = false;
  for (; k <= 9500; ++k) REQUIRE(op.read(at_ms(k)).X_device_stylus.p.norm() == 0.0);
  const double waited_s = op.waitedS();
  CHECK(waited_s == doctest::Approx(9.5 - tele::nsToS(at_ms(t_leave_ms))).epsilon(1e-3));

  // Shown there and not busy: the script goes on from the departure, everything later shifted
  // by the wait, and the wait stops growing.
  view.shown = true;
  (void)op.read(at_ms(k));
  const double shift_s = op.waitedS();
  CHECK(shift_s >= waited_s);
  CHECK(shift_s < waited_s + 0.002);
  Vec3 p_held_base = Vec3::Zero();
  double held_since_s = -1.0;
  for (++k; k <= 30000; ++k) {
    const double t = tele::nsToS(at_ms(k));
    const Vec3 p_base = home.p + op.read(at_ms(k)).X_device_stylus.p;
    if (op.waitedS() == shift_s) {
      // Running: where the twin is at the shifted time.
      CHECK((p_base - twin.scriptedHandPose(t - shift_s).p).norm() < 1e-9);
      CHECK(op.scriptTimeS(at_ms(k)) == doctest::Approx(t - shift_s));
    } else if (held_since_s < 0.0) {
      // The next departure: the display still shows home, so the operator holds there.
      held_since_s = t;
      p_held_base = p_base;
    } else {
      REQUIRE((p_base - p_held_base).norm() == 0.0);
    }
  }
  REQUIRE(held_since_s > 0.0);
  CHECK((p_held_base - home.p).norm() > 0.05);  // the hover point above the pick
  CHECK(op.waitedS() == doctest::Approx(shift_s + (30.0 - held_since_s)).epsilon(1e-3));
  // The display arrives there (within the tolerance): it goes on, for at least a second before
  // the next departure.
  view.p_hand_base = p_held_base + Vec3(0.0, 0.0, 0.0029);
  const double waited2_s = op.waitedS() + 0.001;
  for (; k <= 31000; ++k) (void)op.read(at_ms(k));
  CHECK(op.waitedS() <= waited2_s);
  const Vec3 p_now = home.p + op.read(at_ms(k)).X_device_stylus.p;
  CHECK((p_now - p_held_base).norm() > 1e-3);
}

TEST_CASE("scripted operator: without wait_for_arm, or without a view, it ignores the display") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperatorParams p = paramsAt(home, 6);
  ScriptedOperator reference(p, cell);
  ScriptedOperator ignoring(p, cell);
  FakeView far;
  far.p_hand_base = home.p + Vec3(0.3, 0.0, 0.0);
  far.busy = true;
  ignoring.watch(&far);  // wait_for_arm is false
  p.wait_for_arm = true;
  ScriptedOperator unwatched(p, cell);
  ScriptedOperator unwatching(p, cell);
  unwatching.watch(&far);
  unwatching.watch(nullptr);
  double max_diff = 0.0;
  for (int64_t k = 0; k < 32000; k += 3) {
    const int64_t now = k * tele::kNsPerMs;
    const Vec3 ref = reference.read(now).X_device_stylus.p;
    max_diff = std::max(max_diff, (ignoring.read(now).X_device_stylus.p - ref).norm());
    max_diff = std::max(max_diff, (unwatched.read(now).X_device_stylus.p - ref).norm());
    max_diff = std::max(max_diff, (unwatching.read(now).X_device_stylus.p - ref).norm());
    CHECK(ignoring.scriptTimeS(now) == tele::nsToS(now));
  }
  CHECK(max_diff == 0.0);
  CHECK(ignoring.waitedS() == 0.0);
  CHECK(unwatched.waitedS() == 0.0);
  CHECK(unwatching.waitedS() == 0.0);
}

TEST_CASE("scripted operator: waits at every work waypoint for a lagging display, then is done") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperatorParams p = waitingParams(home);
  p.repeat = false;
  const ScriptedOperator twin(p, cell);
  ScriptedOperator op(p, cell);
  std::vector<Vec3> history;
  history.reserve(80000);
  LaggingView view;
  view.p_hand_history = &history;
  view.lag_ms = 2000;  // longer than any dwell: every departure waits
  op.watch(&view);
  const double cycle_s = op.cycleDurationS();
  int departures = 0, still_ms = 0;
  double first_done_s = -1.0;
  for (size_t k = 0; k < 80000 && first_done_s < 0.0; ++k) {
    const int64_t now = static_cast<int64_t>(k) * tele::kNsPerMs;
    view.now_ms = k;
    Vec3 p_shown = Vec3::Zero();
    bool busy = false;
    const bool shown = view.look(p_shown, busy);
    const Vec3 p_base = home.p + op.read(now).X_device_stylus.p;
    // Leaving a waypoint (still for a while, now moving): the display showed the arm there.
    if (!history.empty() && (p_base - history.back()).norm() > 0.0) {
      if (still_ms > 100) {
        // Work waypoints (start, touch, press, place) wait for the arm; via points do not.
        const bool work = departures == 0 || departures == 3 || departures == 4 || departures == 7;
        CAPTURE(departures);
        if (work) {
          CHECK(shown);
          CHECK((p_shown - history.back()).norm() <= p.arrive_tolerance_m);
        }
        ++departures;
      }
      still_ms = 0;
    } else {
      ++still_ms;
    }
    history.push_back(p_base);
    if (op.done(now)) first_done_s = tele::nsToS(now);
  }
  // Every waypoint but the last is left, each work waypoint once the display showed the arm
  // there; leaving the last (home) ends the task. At the first the display shows nothing before 2
  // s: 1.5 s held.
  CHECK(departures == 9);
  REQUIRE(first_done_s > 0.0);
  CHECK(op.waitedS() > 1.5);
  CHECK(first_done_s == doctest::Approx(cycle_s + op.waitedS()).epsilon(1e-3));
  CHECK(!op.done(tele::sToNs(first_done_s) - tele::kNsPerMs));
  CHECK(op.phaseAt(op.scriptTimeS(tele::sToNs(first_done_s))) == Phase::kDone);
  CHECK((history.back() - home.p).norm() == 0.0);
}

TEST_CASE("scripted operator: done without waiting is the end of a non-repeating cycle") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  ScriptedOperatorParams p = paramsAt(homePose(), 2);
  ScriptedOperator repeating(p, cell);
  p.repeat = false;
  ScriptedOperator once(p, cell);
  CHECK(!once.done(0));  // not started
  const int64_t t0 = 3 * tele::kNsPerS;
  (void)once.read(t0);
  (void)repeating.read(t0);
  const int64_t end = t0 + tele::sToNs(once.cycleDurationS());
  CHECK(!once.done(end - tele::kNsPerMs));
  CHECK(once.done(end + tele::kNsPerMs));
  CHECK(!repeating.done(end + 10 * tele::kNsPerS));
}

TEST_CASE("scripted operator: a watching operator's read does not allocate" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  const tele::WorkCell cell = tele::WorkCell::standard();
  const Pose home = homePose();
  ScriptedOperator op(waitingParams(home), cell);
  FakeView view;
  view.p_hand_base = home.p;
  op.watch(&view);
  tele::test::rtGuardReset();
  {
    tele::test::RtSection rt;
    for (int64_t k = 0; k < 3000; ++k) {
      view.busy = k < 1500;  // held at the first departure until the display is not busy
      (void)op.read(k * tele::kNsPerMs);
      (void)op.waitedS();
      (void)op.done(k * tele::kNsPerMs);
    }
  }
  CHECK(tele::test::rtGuardCounts().total() == 0);
  CHECK(op.waitedS() > 0.5);
}
