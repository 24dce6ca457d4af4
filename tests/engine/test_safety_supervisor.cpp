// The slave's safety rules on virtual time (docs/safety.md): each rule and each transition driven
// tick by tick by hand, with no socket, no arm and no sleep. tests/engine/test_safety.cpp runs the
// same rules through the whole engine.
#include <doctest/doctest.h>

#include "tele/core/clock.hpp"
#include "tele/engine/safety_supervisor.hpp"

using namespace tele;
using Intake = SafetySupervisor::Intake;
using Refusal = SafetySupervisor::Refusal;

namespace {

constexpr int64_t kMs = 1'000'000;

SafetyConfig limits() {
  SafetyConfig c;
  c.link_timeout_ms = 100.0;
  c.workspace_min_m = {-0.3, -0.6, 0.0};
  c.workspace_max_m = {0.9, 0.6, 1.0};
  c.max_hand_speed_m_per_s = 0.5;
  c.max_joint_speed_rad_per_s = 2.0;
  c.contact_stop_N = 40.0;
  return c;
}

ArmState armAt(const Vec3& p, const JointVector& q = JointVector::Zero()) {
  ArmState s;
  s.X_base_hand.p = p;
  s.q = q;
  return s;
}

Pose poseAt(const Vec3& p) {
  Pose x;
  x.p = p;
  return x;
}

// A supervisor and the tick it is at: 1 ms control ticks, the master heard when a test says.
struct Rig {
  RtLog log{1024};
  SafetySupervisor safety{limits(), log};
  int64_t now = 1000 * kMs;
  int64_t heard = 0;
  Vec3 hand{0.4, 0.0, 0.3};

  SafetySupervisor::Stops tick(int64_t dt = kMs) {
    now += dt;
    return safety.onTick(now, heard, armAt(hand));
  }
  // Ticks for `ms` with the master heard at every tick.
  void talk(int ms) {
    for (int i = 0; i < ms; ++i) {
      heard = now + kMs;
      CHECK_FALSE(tick().any());
    }
  }
};

bool stoppedFor(const SafetySupervisor::Stops& s, net::SafetyStop why) {
  for (size_t i = 0; i < s.count; ++i) {
    if (s.reasons[i] == why) return true;
  }
  return false;
}

}  // namespace

TEST_CASE("the watchdog holds nothing before the master is first heard") {
  Rig r;
  for (int i = 0; i < 1000; ++i) CHECK_FALSE(r.tick().any());
  CHECK(r.safety.watchdogStops() == 0);
  CHECK(r.safety.intake(r.now, r.now) == Intake::kCandidate);
}

TEST_CASE("the watchdog stops once when the master is silent past the link timeout") {
  Rig r;
  r.talk(10);
  const int64_t last = r.heard;
  // Exactly at the timeout the link is still up; one tick past it, the arm is held.
  r.now = last + 100 * kMs - kMs;
  CHECK_FALSE(r.tick().any());
  const SafetySupervisor::Stops s = r.tick();
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kWatchdog);
  CHECK(r.safety.watchdogStopped());
  CHECK(r.safety.lastStop() == net::SafetyStop::kWatchdog);
  CHECK(r.safety.state().resume_guard);
  CHECK(r.safety.watchdogJson()["stop_delay_ms"]["count"] == 1);
  // Once per loss: later ticks of the same silence hold nothing more.
  for (int i = 0; i < 50; ++i) CHECK_FALSE(r.tick().any());
  CHECK(r.safety.watchdogStops() == 1);
  CHECK(r.safety.stops() == 1);
  // Held, every command is stale, however fresh.
  CHECK(r.safety.intake(r.now, r.now) == Intake::kStale);
  CHECK(r.safety.watchdogJson()["commands_stale"] == 1);
}

TEST_CASE("a command queued longer than the link timeout is stale") {
  Rig r;
  r.talk(5);
  CHECK(r.safety.intake(r.now - 100 * kMs, r.now) == Intake::kCandidate);
  CHECK(r.safety.intake(r.now - 100 * kMs - 1, r.now) == Intake::kStale);
}

TEST_CASE("after a watchdog stop only a command near the held hand resumes; the guard then ends") {
  Rig r;
  r.talk(5);
  r.now += 200 * kMs;
  REQUIRE(stoppedFor(r.tick(), net::SafetyStop::kWatchdog));
  const Vec3 held = r.hand;
  // The master is heard again: commands go through the intake, but the resume guard stays up.
  r.heard = r.now + kMs;
  CHECK_FALSE(r.tick().any());
  CHECK_FALSE(r.safety.watchdogStopped());
  CHECK(r.safety.watchdogResumes() == 1);
  CHECK(r.safety.intake(r.now, r.now) == Intake::kCandidate);
  CHECK(r.safety.state().resume_guard);
  // 6 mm from where the arm was held: refused, counted, the guard still up.
  const Pose far = poseAt(held + Vec3(0.006, 0.0, 0.0));
  CHECK(r.safety.check(far, r.hand) == Refusal::kResumeGuard);
  CHECK(r.safety.state().refused == 1);
  CHECK(r.safety.watchdogJson()["resume_refused"] == 1);
  // 4 mm: obeyed; commanding it ends the guard and records the offset.
  const Pose near = poseAt(held + Vec3(0.004, 0.0, 0.0));
  CHECK(r.safety.check(near, r.hand) == Refusal::kNone);
  r.safety.commanded(near);
  CHECK_FALSE(r.safety.state().resume_guard);
  const nlohmann::json w = r.safety.watchdogJson();
  CHECK(w["resume_offset_mm"]["count"] == 1);
  CHECK(w["resume_offset_mm"]["p50"].get<double>() == doctest::Approx(4.0).epsilon(0.01));
  // Guard over: the far target is no longer the watchdog's business.
  CHECK(r.safety.check(far, r.hand) == Refusal::kNone);
}

TEST_CASE("the e-stop latches: held once, every command refused, until a clear") {
  Rig r;
  r.talk(5);
  EStopLatch& latch = r.safety.estop();
  CHECK(latch.onMessage(net::EStopAction::kEngage, 7, 100));
  CHECK(latch.engaged());
  const SafetySupervisor::Stops s = r.tick();
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kEStop);
  // A repeated engage (the master resends with its heartbeats) is no new stop.
  CHECK(latch.onMessage(net::EStopAction::kEngage, 7, 110));
  r.heard = r.now + kMs;
  CHECK_FALSE(r.tick().any());
  CHECK(r.safety.intake(r.now, r.now) == Intake::kEStopRefused);
  CHECK(r.safety.intake(r.now, r.now) == Intake::kEStopRefused);
  net::SafetyStateMsg st = r.safety.state();
  CHECK(st.estop_engaged);
  CHECK(st.last_stop == net::SafetyStop::kEStop);
  CHECK(st.last_estop_id == 7);
  CHECK(st.stops == 1);
  CHECK(st.refused == 2);
  // The clear, newer than the newest engage: released at the next tick.
  CHECK(latch.onMessage(net::EStopAction::kClear, 8, 120));
  CHECK_FALSE(latch.engaged());
  r.heard = r.now + kMs;
  CHECK_FALSE(r.tick().any());
  CHECK(r.safety.intake(r.now, r.now) == Intake::kCandidate);
  st = r.safety.state();
  CHECK_FALSE(st.estop_engaged);
  CHECK(st.last_estop_id == 8);
  const nlohmann::json j = r.safety.safetyJson();
  CHECK(j["estop_engagements"] == 1);
  CHECK(j["estop_clears"] == 1);
  CHECK(j["estop_refused"] == 2);
}

TEST_CASE("a clear older than the newest engage is stale and releases nothing") {
  Rig r;
  EStopLatch& latch = r.safety.estop();
  CHECK(latch.onMessage(net::EStopAction::kEngage, 1, 500));
  // Reordered or delayed: sent before the engage.
  CHECK_FALSE(latch.onMessage(net::EStopAction::kClear, 2, 499));
  CHECK(latch.engaged());
  CHECK(latch.staleClears() == 1);
  CHECK(latch.lastRequestId() == 1);
  // A new master may clear the e-stop it finds engaged, whatever its clock says.
  latch.newMaster();
  CHECK(latch.onMessage(net::EStopAction::kClear, 3, 10));
  CHECK_FALSE(latch.engaged());
}

TEST_CASE("an e-stop engaged and cleared between two ticks still holds the arm") {
  Rig r;
  r.talk(5);
  EStopLatch& latch = r.safety.estop();
  CHECK(latch.onMessage(net::EStopAction::kEngage, 1, 100));
  CHECK(latch.onMessage(net::EStopAction::kClear, 2, 200));
  const SafetySupervisor::Stops s = r.tick();
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kEStop);
  CHECK(r.safety.intake(r.now, r.now) == Intake::kCandidate);
}

TEST_CASE("workspace: targets outside the box are refused; a hand found outside is held once") {
  Rig r;
  r.hand = {0.899, 0.0, 0.3};
  r.talk(5);
  CHECK(r.safety.check(poseAt({0.4, 0.0, 0.3}), r.hand) == Refusal::kNone);
  CHECK(r.safety.check(poseAt({0.4, 0.0, -0.0001}), r.hand) == Refusal::kWorkspace);
  CHECK(r.safety.check(poseAt({0.95, 0.0, 0.3}), r.hand) == Refusal::kWorkspace);
  CHECK(r.safety.safetyJson()["workspace_refused"] == 2);
  CHECK(r.safety.state().refused == 2);
  // The measured hand drifts out at 0.1 m/s (within the speed limit); it may pass the box by
  // 1 mm before it is held, and it is held once per excursion.
  int first_stop = -1;
  for (int i = 1; i <= 30; ++i) {
    r.hand.x() += 0.0001;
    r.heard = r.now + kMs;
    if (stoppedFor(r.tick(), net::SafetyStop::kWorkspace)) {
      CHECK(first_stop == -1);
      first_stop = i;
    }
  }
  CHECK(first_stop >= 20);  // 0.899 + 0.0001 i passes 0.901 at i = 20 or 21 (rounding)
  CHECK(first_stop <= 21);
  CHECK(r.safety.safetyJson()["workspace_stops"] == 1);
  // Back inside, then out again (each over a second: no speed stop): a second stop.
  r.hand = {0.5, 0.0, 0.3};
  r.heard = r.now + 1000 * kMs;
  CHECK_FALSE(r.tick(1000 * kMs).any());
  r.hand = {0.5, 0.0, -0.0015};
  r.heard = r.now + 1000 * kMs;
  CHECK(stoppedFor(r.tick(1000 * kMs), net::SafetyStop::kWorkspace));
  CHECK(r.safety.safetyJson()["workspace_stops"] == 2);
}

TEST_CASE("hand and joint speeds over the limits hold the arm; the peaks are kept") {
  Rig r;
  r.talk(2);
  // 0.4 mm in 1 ms: 0.4 m/s, within 0.5.
  r.hand.x() += 0.0004;
  r.heard = r.now + kMs;
  CHECK_FALSE(r.tick().any());
  // 0.6 mm in 1 ms: 0.6 m/s, over.
  r.hand.x() += 0.0006;
  r.heard = r.now + kMs;
  SafetySupervisor::Stops s = r.tick();
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kHandSpeed);
  // A joint at 3 rad/s with the hand still: a joint speed stop.
  JointVector q = JointVector::Zero();
  r.now += kMs;
  r.heard = r.now;
  r.safety.onTick(r.now, r.heard, armAt(r.hand, q));
  q[2] = 0.003;
  r.now += kMs;
  r.heard = r.now;
  s = r.safety.onTick(r.now, r.heard, armAt(r.hand, q));
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kJointSpeed);
  const nlohmann::json j = r.safety.safetyJson();
  CHECK(j["hand_speed_stops"] == 1);
  CHECK(j["joint_speed_stops"] == 1);
  CHECK(j["peak_hand_speed_m_per_s"].get<double>() == doctest::Approx(0.6));
  CHECK(j["peak_joint_speed_rad_per_s"].get<double>() == doctest::Approx(3.0));
  CHECK(r.safety.stops() == 2);
}

TEST_CASE("a contact force over the limit holds once; pressing further is refused until it eases") {
  Rig r;
  r.talk(2);
  const Vec3 up(0.0, 0.0, 1.0);  // the table pushes the tool up
  CHECK_FALSE(r.safety.onForce(up * 39.0));
  CHECK(r.safety.onForce(up * 41.0));
  CHECK(r.safety.contactStopped());
  CHECK(r.safety.lastStop() == net::SafetyStop::kContact);
  CHECK_FALSE(r.safety.onForce(up * 45.0));  // still in contact: no second stop
  // Down (into the contact) by more than 0.05 mm: refused; sideways and up: obeyed.
  CHECK(r.safety.check(poseAt(r.hand - up * 0.0001), r.hand) == Refusal::kContact);
  CHECK(r.safety.check(poseAt(r.hand - up * 0.00004), r.hand) == Refusal::kNone);
  CHECK(r.safety.check(poseAt(r.hand + Vec3(0.01, 0.0, 0.0)), r.hand) == Refusal::kNone);
  CHECK(r.safety.check(poseAt(r.hand + up * 0.01), r.hand) == Refusal::kNone);
  // Easing to 35 N (above 80 % of 40) keeps the stop; below 32 N releases it.
  CHECK_FALSE(r.safety.onForce(up * 35.0));
  CHECK(r.safety.contactStopped());
  CHECK_FALSE(r.safety.onForce(up * 31.0));
  CHECK_FALSE(r.safety.contactStopped());
  CHECK(r.safety.check(poseAt(r.hand - up * 0.0001), r.hand) == Refusal::kNone);
  const nlohmann::json j = r.safety.safetyJson();
  CHECK(j["contact_stops"] == 1);
  CHECK(j["contact_refused"] == 1);
  CHECK(j["peak_force_N"].get<double>() == doctest::Approx(45.0));
}

TEST_CASE("one tick reports every rule that fired, in order, and counts each stop") {
  Rig r;
  r.talk(2);
  r.safety.estop().onMessage(net::EStopAction::kEngage, 1, 1);
  // Silent past the timeout, the e-stop engaged and the hand jumped out of the box at once.
  r.now += 200 * kMs;
  r.hand = {0.4, 0.0, -0.5};
  const SafetySupervisor::Stops s = r.tick();
  REQUIRE(s.count == 4);
  CHECK(s.reasons[0] == net::SafetyStop::kWatchdog);
  CHECK(s.reasons[1] == net::SafetyStop::kEStop);
  CHECK(s.reasons[2] == net::SafetyStop::kHandSpeed);
  CHECK(s.reasons[3] == net::SafetyStop::kWorkspace);
  CHECK(r.safety.stops() == 4);
  CHECK(r.safety.state().stops == 4);
  CHECK(r.safety.lastStop() == net::SafetyStop::kWorkspace);
}

TEST_CASE("the supervisor's decisions are real-time safe: the log never blocks when full") {
  RtLog small{4};
  SafetySupervisor safety{limits(), small};
  const Vec3 up(0.0, 0.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    safety.onForce(up * (i % 2 == 0 ? 50.0 : 0.0));
  }
  CHECK(safety.safetyJson()["contact_stops"] == 50);
  CHECK(small.dropped() > 0);
}

TEST_CASE("a device fault holds once, drops commands, and resumes behind the guard") {
  Rig r;
  r.talk(5);
  const Vec3 held = r.hand;
  r.now += kMs;
  r.heard = r.now;
  SafetySupervisor::Stops s = r.safety.onTick(r.now, r.heard, armAt(r.hand), false);
  REQUIRE(s.count == 1);
  CHECK(s.reasons[0] == net::SafetyStop::kDevice);
  CHECK(r.safety.deviceStopped());
  CHECK(r.safety.state().resume_guard);
  // A faulted arm's state is no measurement: a wild one neither stops for speed nor workspace.
  for (int i = 0; i < 20; ++i) {
    r.now += kMs;
    r.heard = r.now;
    CHECK_FALSE(r.safety.onTick(r.now, r.heard, armAt({5.0 * i, 0.0, -3.0}), false).any());
    CHECK(r.safety.intake(r.now, r.now) == Intake::kStale);
  }
  CHECK(r.safety.safetyJson()["device_dropped_commands"] == 20);
  CHECK(r.safety.safetyJson()["device_stops"] == 1);
  // Ok again, measured back where it was held: no speed stop across the fault, and the guard.
  r.hand = held;
  CHECK_FALSE(r.tick().any());
  CHECK_FALSE(r.safety.deviceStopped());
  CHECK(r.safety.intake(r.now, r.now) == Intake::kCandidate);
  CHECK(r.safety.check(poseAt(held + Vec3(0.0, 0.01, 0.0)), r.hand) == Refusal::kResumeGuard);
  CHECK(r.safety.check(poseAt(held + Vec3(0.0, 0.002, 0.0)), r.hand) == Refusal::kNone);
  r.safety.commanded(poseAt(held + Vec3(0.0, 0.002, 0.0)));
  CHECK_FALSE(r.safety.state().resume_guard);
  CHECK(r.safety.lastStop() == net::SafetyStop::kDevice);
  CHECK(r.safety.stops() == 1);
}
