// The arm mirror: it forwards to the inner arm, its view follows the arm after each publication,
// a reader thread never sees a torn state, the view refuses commands, and the mirror's paths do
// not allocate.
#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

#include "rt_guard.hpp"
#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/clock.hpp"
#include "tele/drivers/arm_mirror.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "wait_for.hpp"

namespace {

using tele::ArmState;
using tele::CommandResult;
using tele::MirroredArm;
using tele::Pose;
using tele::SimArm;
using tele::SimArmParams;
using tele::Vec3;

constexpr int64_t kStepNs = tele::kNsPerMs;  // 1 kHz control loop

bool sameState(const ArmState& a, const ArmState& b) {
  return a.q == b.q && a.X_base_hand.p == b.X_base_hand.p &&
         a.X_base_hand.q.coeffs() == b.X_base_hand.q.coeffs() &&
         a.X_base_sensor.p == b.X_base_sensor.p &&
         a.X_base_sensor.q.coeffs() == b.X_base_sensor.q.coeffs() &&
         a.v_hand_base == b.v_hand_base && a.moving == b.moving && a.motion_id == b.motion_id;
}

// A state is whole when its poses are the forward kinematics of its joint angles (SimArm sets
// all three together); a torn read mixes steps, which differ by far more than the tolerance
// while the arm moves.
bool consistent(const tele::ArmKinematics& kin, const ArmState& s) {
  constexpr double kTol = 1e-12;
  const Pose X_hand = kin.forward(s.q);
  const Pose X_sensor = kin.sensorPose(s.q);
  return (X_hand.p - s.X_base_hand.p).norm() <= kTol &&
         (X_hand.q.coeffs() - s.X_base_hand.q.coeffs()).norm() <= kTol &&
         (X_sensor.p - s.X_base_sensor.p).norm() <= kTol &&
         (X_sensor.q.coeffs() - s.X_base_sensor.q.coeffs()).norm() <= kTol;
}

// Hand target on a 5 cm circle around home, one turn every 2 s of arm time: streamed targets
// keep the arm moving, so consecutive states differ.
Pose circleTarget(const SimArm& arm, int64_t t_ns) {
  const double a = 3.14159265358979323846 * tele::nsToS(t_ns);
  Pose X = arm.homePose();
  X.p += 0.05 * Vec3(std::cos(a), std::sin(a), 0.0);
  return X;
}

}  // namespace

TEST_CASE("arm mirror: starts published, forwards every call, the view follows each update") {
  SimArm sim(SimArmParams{});
  MirroredArm arm(sim);
  const tele::RobotArm& view = arm.view();
  CHECK(arm.publications() == 1);
  CHECK(sameState(view.state(), sim.state()));
  CHECK(&arm.state() == &sim.state());  // the owner sees the live state
  CHECK(view.homePose().p == sim.homePose().p);
  CHECK(view.homePose().q.coeffs() == sim.homePose().q.coeffs());
  CHECK(arm.homePose().p == sim.homePose().p);

  arm.open();
  CHECK(arm.publications() == 2);

  // A command goes to the inner arm; the view shows it from the next update.
  Pose target = arm.homePose();
  target.p += Vec3(0.0, 0.06, -0.04);
  REQUIRE(arm.commandHandPose(target, 0) == CommandResult::kAccepted);
  CHECK(sim.state().moving);
  CHECK(sim.state().motion_id == 1);
  CHECK_FALSE(view.state().moving);
  CHECK(view.state().motion_id == 0);
  CHECK(arm.commandHandPose(target, 0) == CommandResult::kUnchanged);
  Pose bad = target;
  bad.p.x() = std::nan("");
  CHECK(arm.commandHandPose(bad, 0) == CommandResult::kInvalid);

  int64_t t_ns = 0;
  for (int i = 0; i < 200; ++i) {
    t_ns += kStepNs;
    arm.update(t_ns);
    REQUIRE(sameState(view.state(), sim.state()));
  }
  CHECK(view.state().moving);
  CHECK(view.state().motion_id == 1);
  CHECK((view.state().X_base_hand.p - arm.homePose().p).norm() > 1e-4);  // it has moved
  CHECK(arm.publications() == 202);

  // hold() stops the inner arm and publishes the stop.
  arm.hold(t_ns);
  CHECK_FALSE(sim.state().moving);
  CHECK(sameState(view.state(), sim.state()));
  CHECK(arm.publications() == 203);

  // Speed limits go to the inner arm: its next plan keeps within them.
  arm.setSpeedLimits(0.01, 0.0);
  target.p += Vec3(0.0, -0.05, 0.0);
  REQUIRE(arm.commandHandPose(target, t_ns) == CommandResult::kAccepted);
  CHECK(sim.slowedPlans() == 1);
  CHECK(sim.plannedHandSpeed() <= 0.01);
  arm.close();
}

TEST_CASE("arm mirror: the view refuses commands and never moves the arm") {
  SimArm sim(SimArmParams{});
  MirroredArm arm(sim);
  // view() hands out a const reference; the View itself is not const, so this cast is defined.
  // It checks that a caller that gets hold of a mutable view still cannot steer the arm.
  auto& view = const_cast<tele::RobotArm&>(arm.view());
  const ArmState before = sim.state();
  Pose target = sim.homePose();
  target.p += Vec3(0.0, 0.05, 0.0);
  CHECK(view.commandHandPose(target, 0) == CommandResult::kInvalid);
  CHECK(view.commandHandPose(sim.homePose(), 0) == CommandResult::kInvalid);
  view.update(10 * kStepNs);
  view.hold(10 * kStepNs);
  view.open();
  view.close();
  CHECK(sameState(sim.state(), before));
  CHECK_FALSE(sim.state().moving);
  CHECK(arm.publications() == 1);
  CHECK(sameState(view.state(), before));
  // The inner arm still takes commands through the mirror.
  CHECK(arm.commandHandPose(target, 0) == CommandResult::kAccepted);
}

TEST_CASE("arm mirror: a reader thread never sees a torn state while the arm is stepped") {
  SimArm sim(SimArmParams{});
  MirroredArm arm(sim);
  const tele::ArmKinematics kin(tele::ArmGeometry{});
  std::atomic<bool> reader_started{false};
  std::atomic<bool> stop{false};
  std::atomic<int64_t> steps{0};
  constexpr int kWantedChanges = 2000;    // distinct states the reader must observe
  constexpr int64_t kMaxSteps = 4000000;  // 4000 s of arm time: bounds a stuck reader

  // Control thread: streams targets and steps the arm as fast as it can, as the 1 kHz loop does
  // (faster: more publications overlap the reader's copies).
  std::thread writer([&] {
    while (!reader_started.load(std::memory_order_acquire)) std::this_thread::yield();
    int64_t t_ns = 0;
    for (int64_t i = 0; i < kMaxSteps && !stop.load(std::memory_order_relaxed); ++i) {
      t_ns += kStepNs;
      if (i % 20 == 0) (void)arm.commandHandPose(circleTarget(sim, t_ns), t_ns);
      arm.update(t_ns);
      steps.store(i + 1, std::memory_order_relaxed);
      // On a loaded machine both threads may share one CPU: let the reader in now and then.
      if (i % 200 == 0) std::this_thread::yield();
    }
    stop.store(true, std::memory_order_release);
  });

  // Camera thread stand-in: reads the view, checks each state, counts changes.
  int changes = 0;
  int64_t reads = 0;
  int64_t torn = 0;
  int64_t moving = 0;
  std::thread reader([&] {
    const tele::RobotArm& view = arm.view();
    tele::JointVector last_q = view.state().q;
    reader_started.store(true, std::memory_order_release);
    while (changes < kWantedChanges && !stop.load(std::memory_order_acquire)) {
      const ArmState& s = view.state();
      ++reads;
      if (!consistent(kin, s)) ++torn;
      if (s.moving) ++moving;
      if (s.q != last_q) {
        ++changes;
        last_q = s.q;
      }
    }
    stop.store(true, std::memory_order_release);
  });
  reader.join();
  writer.join();

  MESSAGE("reads " << reads << ", changes seen " << changes << ", writer steps " << steps.load());
  CHECK(torn == 0);
  CHECK(changes == kWantedChanges);
  CHECK(moving > 0);
  CHECK(sim.ikFailures() == 0);
}

TEST_CASE("arm mirror: a sim camera renders the view while the control thread steps the arm") {
  SimArm sim(SimArmParams{});
  MirroredArm arm(sim);
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCameraParams params;
  params.format.width = 160;
  params.format.height = 120;
  params.noise_sigma = 0.0;
  tele::SimCamera cam(arm.view(), cell, params);
  cam.setFollowHand(true);
  std::vector<uint8_t> rgb(160 * 120 * 3);
  const tele::RgbImageView image{rgb.data(), 160, 120, 160 * 3};
  std::atomic<bool> stop{false};
  std::atomic<int64_t> arm_t_ns{0};

  // Control thread: the owner of the arm.
  std::thread control([&] {
    int64_t t_ns = 0;
    while (!stop.load(std::memory_order_acquire)) {
      t_ns += kStepNs;
      if (t_ns % (20 * kStepNs) == 0) (void)arm.commandHandPose(circleTarget(sim, t_ns), t_ns);
      arm.update(t_ns);
      arm_t_ns.store(t_ns, std::memory_order_release);
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
  });

  // Camera thread (this one): frames until the arm has visibly moved between two of them.
  REQUIRE(tele::test::waitFor([&] { return arm_t_ns.load() > 50 * kStepNs; }, 60.0));
  REQUIRE(cam.capture(arm_t_ns.load(), image).ok);
  const Vec3 p_tool_first = cam.jointPositions()[5];
  const bool moved = tele::test::waitFor(
      [&] {
        if (!cam.capture(arm_t_ns.load(), image).ok) return false;
        return (cam.jointPositions()[5] - p_tool_first).norm() > 1e-3;
      },
      60.0);
  stop.store(true, std::memory_order_release);
  control.join();
  CHECK(moved);
  CHECK(cam.state().follow_hand);
}

TEST_CASE("arm mirror: update, hold and the view's state do not allocate" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  SimArm sim(SimArmParams{});
  MirroredArm arm(sim);
  const tele::RobotArm& view = arm.view();
  tele::test::rtGuardReset();
  {
    tele::test::RtSection rt;
    int64_t t_ns = 0;
    for (int i = 0; i < 100; ++i) {
      t_ns += kStepNs;
      if (i % 20 == 0) (void)arm.commandHandPose(circleTarget(sim, t_ns), t_ns);
      arm.update(t_ns);
      (void)view.state();
    }
    arm.hold(t_ns);
    (void)view.homePose();
  }
  const tele::test::RtGuardCounts n = tele::test::rtGuardCounts();
  CHECK(n.alloc == 0);
  CHECK(n.dealloc == 0);
  CHECK(n.lock == 0);
  CHECK(n.total() == 0);
}
