// Kinematics of the simulated arm, and a program-wide check that the drivers' real-time paths
// do not allocate (this file replaces the global operator new with a counting one).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <random>

#include "counting_new.hpp"
#include "tele/arm/kinematics.hpp"
#include "tele/core/clock.hpp"
#include "tele/sim/scripted_operator.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_fts.hpp"

namespace {

using tele::ArmGeometry;
using tele::ArmKinematics;
using tele::JointVector;
using tele::Pose;
using tele::Vec3;

constexpr double kPi = 3.14159265358979323846;

// A random configuration within the limits, away from them by `margin` rad.
JointVector randomJoints(std::mt19937_64& rng, const ArmGeometry& g, double margin) {
  JointVector q;
  for (int i = 0; i < tele::kArmJoints; ++i) {
    std::uniform_real_distribution<double> u(g.q_min[i] + margin, g.q_max[i] - margin);
    q[i] = u(rng);
  }
  return q;
}

double positionError(const Pose& a, const Pose& b) {
  return (a.p - b.p).norm();
}
double angleError(const Pose& a, const Pose& b) {
  return a.q.angularDistance(b.q);
}

}  // namespace

TEST_CASE("kinematics: home pose is above the table, in front of the base, pointing down") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  const Pose home = k.forward(g.q_home);
  CHECK(k.withinLimits(g.q_home));
  CHECK(home.p.z() > 0.05);
  CHECK(home.p.x() > 0.3);
  CHECK(home.p.x() < 0.5);
  CHECK(std::abs(home.p.y()) < 1e-9);
  const Vec3 tool_z = home.q * Vec3::UnitZ();
  CHECK(tool_z.dot(-Vec3::UnitZ()) > std::cos(1.0 * kPi / 180.0));
  // The sensor sits tool_length_m up the tool axis from the hand.
  const Pose sensor = k.sensorPose(g.q_home);
  CHECK((home.p - sensor.p - g.tool_length_m * tool_z).norm() < 1e-12);
  CHECK(angleError(home, sensor) < 1e-12);
}

TEST_CASE("kinematics: forward kinematics of known configurations") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  // Straight up: everything stacked on the z axis, tool pointing up.
  const Pose up = k.forward(JointVector::Zero());
  const double reach =
      g.base_height_m + g.upper_arm_m + g.forearm_m + g.wrist_to_flange_m + g.tool_length_m;
  CHECK(positionError(up, Pose{Vec3(0.0, 0.0, reach), tele::Quat::Identity()}) < 1e-12);
  CHECK(angleError(up, Pose{}) < 1e-12);
  // Shoulder pitched 90 deg, joint 1 at 90 deg: the arm lies along +y at shoulder height.
  JointVector q = JointVector::Zero();
  q[0] = kPi / 2.0;
  q[1] = kPi / 2.0;
  const Pose side = k.forward(q);
  CHECK((side.p - Vec3(0.0, reach - g.base_height_m, g.base_height_m)).norm() < 1e-12);
  CHECK((side.q * Vec3::UnitZ() - Vec3::UnitY()).norm() < 1e-12);
}

TEST_CASE("kinematics: IK round trip on random configurations") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  std::mt19937_64 rng(42);
  int checked = 0;
  for (int n = 0; n < 3000; ++n) {
    const JointVector q_true = randomJoints(rng, g, 1e-3);
    if (std::abs(std::sin(q_true[4])) < 1e-3) continue;  // wrist singularity: tested below
    const Pose X = k.forward(q_true);
    ++checked;

    // Seeded with the truth, the nearest solution is the truth itself.
    JointVector q_ik;
    REQUIRE(k.inverse(X, q_true, q_ik));
    CHECK((q_ik - q_true).cwiseAbs().maxCoeff() < 1e-6);
    const Pose X_ik = k.forward(q_ik);
    CHECK(positionError(X_ik, X) < 1e-9);
    CHECK(angleError(X_ik, X) < 1e-9);

    // From an unrelated seed: some solution within the limits, with the same pose.
    JointVector q_other;
    REQUIRE(k.inverse(X, g.q_home, q_other));
    CHECK(k.withinLimits(q_other));
    const Pose X_other = k.forward(q_other);
    CHECK(positionError(X_other, X) < 1e-9);
    CHECK(angleError(X_other, X) < 1e-9);
  }
  CHECK(checked > 2900);
}

TEST_CASE("kinematics: IK picks the branch nearest to the seed") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  // Elbow up and elbow down, wrist flipped or not: each is found from a seed next to it.
  const JointVector q_a = (JointVector() << 0.3, 0.6, 1.1, 0.4, 0.9, -0.2).finished();
  const Pose X = k.forward(q_a);
  JointVector q_elbow;
  REQUIRE(k.inverse(X, q_a, q_elbow));
  CHECK((q_elbow - q_a).norm() < 1e-9);
  // The other elbow: q3 -> -q3 with the shoulder moved to keep the wrist centre.
  JointVector q_b = q_a;
  q_b[1] = q_a[1] + q_a[2];  // symmetric triangle (equal link lengths)
  q_b[2] = -q_a[2];
  JointVector q_b_ik;
  REQUIRE(k.inverse(X, q_b, q_b_ik));
  CHECK(q_b_ik[2] < 0.0);
  CHECK(positionError(k.forward(q_b_ik), X) < 1e-9);
  CHECK(angleError(k.forward(q_b_ik), X) < 1e-9);
  // The flipped wrist: (q4+π, -q5, q6+π).
  JointVector q_flip = q_a;
  q_flip[3] = q_a[3] + kPi - 2.0 * kPi;
  q_flip[4] = -q_a[4];
  q_flip[5] = q_a[5] + kPi;
  JointVector q_flip_ik;
  REQUIRE(k.inverse(X, q_flip, q_flip_ik));
  CHECK((q_flip_ik - q_flip).norm() < 1e-9);
}

TEST_CASE("kinematics: wrist singularity keeps q4 from the seed") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  const JointVector q = (JointVector() << 0.2, 0.7, 1.3, 0.5, 0.0, 0.4).finished();
  const Pose X = k.forward(q);
  JointVector seed = q;
  seed[3] = -0.8;
  JointVector q_ik;
  REQUIRE(k.inverse(X, seed, q_ik));
  CHECK(q_ik[3] == -0.8);
  CHECK(std::abs(q_ik[4]) < 1e-9);
  CHECK(std::abs(q_ik[3] + q_ik[5] - (q[3] + q[5])) < 1e-12);
  CHECK(positionError(k.forward(q_ik), X) < 1e-9);
  CHECK(angleError(k.forward(q_ik), X) < 1e-9);
}

TEST_CASE("kinematics: IK stays accurate next to the wrist singularity") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  for (const double q5 : {1e-2, 1e-3, 1e-4, 1e-5, 2e-6}) {
    CAPTURE(q5);
    const JointVector q = (JointVector() << -0.4, 0.5, 1.4, 1.1, q5, -0.7).finished();
    const Pose X = k.forward(q);
    JointVector seed = q;
    seed[3] = 0.2;  // a seed far from the true q4
    JointVector q_ik;
    REQUIRE(k.inverse(X, seed, q_ik));
    CHECK(positionError(k.forward(q_ik), X) < 1e-9);
    CHECK(angleError(k.forward(q_ik), X) < 1e-9);
  }
  // Inside the singular band (|sin q5| < 1e-6) q4 comes from the seed; the pose error is bounded
  // by |q5|.
  const JointVector q = (JointVector() << -0.4, 0.5, 1.4, 1.1, 5e-7, -0.7).finished();
  const Pose X = k.forward(q);
  JointVector seed = q;
  seed[3] = 0.2;
  JointVector q_ik;
  REQUIRE(k.inverse(X, seed, q_ik));
  CHECK(q_ik[3] == 0.2);
  CHECK(angleError(k.forward(q_ik), X) < 5e-7);
  CHECK(positionError(k.forward(q_ik), X) < 1e-7);
}

TEST_CASE("kinematics: IK refuses targets out of reach") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  const Pose home = k.forward(g.q_home);
  JointVector q;
  Pose far = home;
  far.p = Vec3(1.5, 0.0, 0.3);
  CHECK_FALSE(k.inverse(far, g.q_home, q));
  // Just beyond full stretch of shoulder -> wrist centre along +x.
  Pose stretched;
  stretched.q = tele::Quat(Eigen::AngleAxisd(kPi / 2.0, Vec3::UnitY()));  // tool along +x
  const double reach = g.upper_arm_m + g.forearm_m + g.wrist_to_flange_m + g.tool_length_m;
  stretched.p = Vec3(reach - 1e-4, 0.0, g.base_height_m);
  CHECK(k.inverse(stretched, g.q_home, q));
  stretched.p.x() = reach + 1e-4;
  CHECK_FALSE(k.inverse(stretched, g.q_home, q));
  // Non-finite poses.
  Pose bad = home;
  bad.p.x() = std::nan("");
  CHECK_FALSE(k.inverse(bad, g.q_home, q));
}

TEST_CASE("kinematics: IK refuses targets that need joints beyond their limits") {
  ArmGeometry narrow;
  narrow.q_min[0] = -1.0;
  narrow.q_max[0] = 1.0;
  narrow.q_min[1] = -0.3;
  const ArmKinematics k_narrow(narrow);
  const ArmKinematics k_default{ArmGeometry{}};
  // Facing 2 rad round: joint 1 would need 2.0 (front) or 2 - π (leaning back, q2 < -0.3).
  const JointVector q = (JointVector() << 2.0, 0.8, 1.0, 0.0, 1.2, 0.0).finished();
  const Pose X = k_default.forward(q);
  JointVector out;
  CHECK(k_default.inverse(X, ArmGeometry{}.q_home, out));
  CHECK_FALSE(k_narrow.inverse(X, narrow.q_home, out));
  // A tool pointing back and down at the base from in front of it needs |q5| > 2 rad in every
  // branch: refused with the default limits, accepted once the wrist may pitch ±π.
  const ArmGeometry g;
  const ArmKinematics k(g);
  ArmGeometry wide;
  wide.q_min[4] = -kPi;
  wide.q_max[4] = kPi;
  const ArmKinematics k_wide(wide);
  Pose back;
  back.q = tele::Quat(Eigen::AngleAxisd(-(kPi / 2.0 + 0.6), Vec3::UnitY()));
  const Vec3 p_wrist(0.21, 0.0, g.base_height_m + 0.55);
  back.p = p_wrist + (g.wrist_to_flange_m + g.tool_length_m) * (back.q * Vec3::UnitZ());
  CHECK_FALSE(k.inverse(back, g.q_home, out));
  REQUIRE(k_wide.inverse(back, g.q_home, out));
  CHECK(std::abs(out[4]) > 2.0);
  CHECK(positionError(k_wide.forward(out), back) < 1e-9);
}

TEST_CASE("kinematics: every IK solution respects the joint limits") {
  const ArmGeometry g;
  const ArmKinematics k(g);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(-0.7, 0.7), uz(-0.3, 1.0), ua(-kPi, kPi);
  int solved = 0;
  for (int n = 0; n < 3000; ++n) {
    Pose X;
    // One draw per statement (argument evaluation order is unspecified).
    for (int i = 0; i < 3; ++i) X.p[i] = i < 2 ? ux(rng) : uz(rng);
    Vec3 axis;
    for (int i = 0; i < 3; ++i) axis[i] = ux(rng);
    X.q = tele::Quat(Eigen::AngleAxisd(ua(rng), axis.normalized()));
    JointVector q;
    if (!k.inverse(X, randomJoints(rng, g, 0.0), q)) continue;
    ++solved;
    CHECK(k.withinLimits(q));
    CHECK(positionError(k.forward(q), X) < 1e-9);
    CHECK(angleError(k.forward(q), X) < 1e-8);
  }
  CHECK(solved > 300);
}

TEST_CASE("drivers: real-time paths do not allocate") {
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimArm arm(tele::SimArmParams{});
  tele::SimFts fts(arm, cell, tele::SimFtsParams{});
  tele::ScriptedOperatorParams op_params;
  op_params.X_base_hand_home = arm.homePose();
  tele::ScriptedOperator op(op_params, cell);
  const ArmKinematics& k = arm.kinematics();
  const Pose home = arm.homePose();
  Pose target = home;
  JointVector q;
  double sink = 0.0;

  const long before = tele::test::newCalls();
  for (int64_t i = 0; i < 3000; ++i) {
    const int64_t now_ns = i * tele::kNsPerMs;
    const tele::HapticSample s = op.read(now_ns);
    target.p = home.p + s.X_device_stylus.p + Vec3(0.0, 0.0, -0.00005 * static_cast<double>(i));
    (void)arm.commandHandPose(target, now_ns);
    arm.update(now_ns);
    const tele::FtReading r = fts.sample(now_ns);
    op.writeForce(r.w_sensor.force_N, now_ns);
    sink += k.inverse(arm.state().X_base_hand, arm.state().q, q) ? q[0] : 0.0;
    tele::Contact c;
    sink += tele::sphereContact(cell, arm.state().X_base_hand.p, 0.01, c) ? 1.0 : 0.0;
  }
  arm.hold(3000 * tele::kNsPerMs);
  const long after = tele::test::newCalls();
  CHECK(after == before);
  CHECK(std::isfinite(sink));
}
