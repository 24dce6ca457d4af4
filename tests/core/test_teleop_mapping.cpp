#include <doctest/doctest.h>

#include <cmath>
#include <numbers>

#include "tele/core/teleop_mapping.hpp"

namespace {

using tele::Pose;
using tele::Quat;
using tele::TeleopMapping;
using tele::TeleopParams;
using tele::Vec3;

constexpr double kTol = 1e-12;
constexpr double kPi = std::numbers::pi;

Quat axisAngle(double angle_rad, const Vec3& axis) {
  return Quat(Eigen::AngleAxisd(angle_rad, axis.normalized()));
}

Pose pose(const Vec3& p, const Quat& q = Quat::Identity()) {
  Pose x;
  x.p = p;
  x.q = q;
  return x;
}

Pose home() {
  return pose(Vec3(0.45, -0.10, 0.30), axisAngle(kPi, Vec3::UnitX()));
}

bool samePosition(const Vec3& a, const Vec3& b, double tol = kTol) {
  return (a - b).norm() <= tol;
}
bool sameOrientation(const Quat& a, const Quat& b, double tol = 1e-9) {
  return a.angularDistance(b) <= tol;
}

}  // namespace

TEST_CASE("teleop: the first update anchors without a jump") {
  TeleopParams params;
  params.position_scale = 0.5;
  TeleopMapping map(params, home());
  CHECK(map.reindexCount() == 0);

  // The stylus is far from the origin and rotated: the hand must stay at home all the same.
  const Pose s0 = pose(Vec3(0.3, 0.2, -0.1), axisAngle(1.0, Vec3(1, 2, 3)));
  const Pose t0 = map.update(s0, 0);
  CHECK(samePosition(t0.p, home().p));
  CHECK(sameOrientation(t0.q, home().q));
  CHECK(map.reindexCount() == 1);
  CHECK_FALSE(map.clutched());

  // Holding the stylus still keeps the hand still.
  const Pose t1 = map.update(s0, 0);
  CHECK(samePosition(t1.p, home().p));
  CHECK(sameOrientation(t1.q, home().q));
  CHECK(map.reindexCount() == 1);
}

TEST_CASE("teleop: position scale") {
  for (const double scale : {1.0, 0.25, 3.0}) {
    CAPTURE(scale);
    TeleopParams params;
    params.position_scale = scale;
    TeleopMapping map(params, home());
    const Pose s0 = pose(Vec3(0.01, 0.02, 0.03));
    map.update(s0, 0);
    const Vec3 d(0.04, -0.02, 0.01);
    const Pose t = map.update(pose(s0.p + d), 0);
    CHECK(samePosition(t.p, home().p + scale * d));
    CHECK(samePosition(map.target().p, t.p));
    // Motion is relative to the anchor, not incremental: returning to s0 returns home.
    CHECK(samePosition(map.update(s0, 0).p, home().p));
  }
}

TEST_CASE("teleop: clutch holds the target and re-indexes without a jump") {
  TeleopParams params;
  params.position_scale = 0.5;
  TeleopMapping map(params, home());
  const Pose s0 = pose(Vec3::Zero());
  map.update(s0, 0);
  const Pose moved = map.update(pose(Vec3(0.10, 0, 0)), tele::kButtonGripper);
  REQUIRE(samePosition(moved.p, home().p + Vec3(0.05, 0, 0)));

  // Clutch held: the operator re-centres the stylus, the hand does not follow.
  for (const double x : {0.08, 0.0, -0.2}) {
    const Pose t = map.update(pose(Vec3(x, 0.1, 0), axisAngle(0.7, Vec3::UnitZ())),
                              tele::kButtonClutch | tele::kButtonGripper);
    CHECK(map.clutched());
    CHECK(samePosition(t.p, moved.p));
    CHECK(sameOrientation(t.q, moved.q));
  }
  CHECK(map.reindexCount() == 1);

  // Release at a new stylus pose: no jump, and motion resumes from there.
  const Pose s1 = pose(Vec3(-0.2, 0.1, 0), axisAngle(0.7, Vec3::UnitZ()));
  const Pose released = map.update(s1, 0);
  CHECK_FALSE(map.clutched());
  CHECK(map.reindexCount() == 2);
  CHECK(samePosition(released.p, moved.p));
  CHECK(sameOrientation(released.q, moved.q));

  const Pose after = map.update(pose(s1.p + Vec3(0, 0, 0.02), s1.q), 0);
  CHECK(samePosition(after.p, moved.p + Vec3(0, 0, 0.01)));
  CHECK(sameOrientation(after.q, moved.q));
}

TEST_CASE("teleop: clutch held from the very first update") {
  TeleopMapping map(TeleopParams{}, home());
  CHECK(samePosition(map.update(pose(Vec3(1, 1, 1)), tele::kButtonClutch).p, home().p));
  CHECK(map.clutched());
  CHECK(map.reindexCount() == 0);
  CHECK(samePosition(map.update(pose(Vec3(2, 2, 2)), 0).p, home().p));
  CHECK(map.reindexCount() == 1);
  CHECK(samePosition(map.update(pose(Vec3(2, 2, 2.5)), 0).p, home().p + Vec3(0, 0, 0.5)));
}

TEST_CASE("teleop: a rotated device frame maps position and orientation into the base frame") {
  // The device is mounted turned 90 degrees about the base z axis: device x is base y,
  // device y is base -x.
  TeleopParams params;
  params.position_scale = 2.0;
  params.R_base_device = axisAngle(kPi / 2, Vec3::UnitZ());
  TeleopMapping map(params, home());

  const Quat q0 = axisAngle(0.4, Vec3(0.3, -1.0, 0.5));  // arbitrary stylus orientation
  const Pose s0 = pose(Vec3(0.05, 0.0, 0.0), q0);
  map.update(s0, 0);

  SUBCASE("translation") {
    const Pose tx = map.update(pose(s0.p + Vec3(0.01, 0, 0), q0), 0);
    CHECK(samePosition(tx.p, home().p + Vec3(0, 0.02, 0)));
    const Pose ty = map.update(pose(s0.p + Vec3(0, 0.01, 0), q0), 0);
    CHECK(samePosition(ty.p, home().p + Vec3(-0.02, 0, 0)));
    const Pose tz = map.update(pose(s0.p + Vec3(0, 0, 0.01), q0), 0);
    CHECK(samePosition(tz.p, home().p + Vec3(0, 0, 0.02)));
  }

  SUBCASE("rotation about a device axis is the same rotation about the base axis") {
    const double angle = 0.3;
    // The stylus turns by `angle` about device x (a rotation expressed in the device frame).
    const Pose s1 = pose(s0.p, axisAngle(angle, Vec3::UnitX()) * q0);
    const Pose t = map.update(s1, 0);
    // Device x is base y, so the hand turns by `angle` about base y; position is unchanged.
    const Quat expected = axisAngle(angle, Vec3::UnitY()) * home().q;
    CHECK(sameOrientation(t.q, expected));
    CHECK(samePosition(t.p, home().p));
    CHECK(std::abs(t.q.norm() - 1.0) < 1e-12);
  }

  SUBCASE("orientation mapping off keeps the anchored orientation") {
    TeleopParams p2 = params;
    p2.map_orientation = false;
    TeleopMapping fixed(p2, home());
    fixed.update(s0, 0);
    const Pose t =
        fixed.update(pose(s0.p + Vec3(0.01, 0, 0), axisAngle(1.0, Vec3::UnitX()) * q0), 0);
    CHECK(sameOrientation(t.q, home().q));
    CHECK(samePosition(t.p, home().p + Vec3(0, 0.02, 0)));
  }
}

TEST_CASE("teleop: a non-normalized R_base_device is normalized") {
  TeleopParams params;
  params.R_base_device = Quat(2.0 * axisAngle(kPi / 2, Vec3::UnitZ()).coeffs());
  TeleopMapping map(params, home());
  map.update(pose(Vec3::Zero()), 0);
  CHECK(samePosition(map.update(pose(Vec3(0.01, 0, 0)), 0).p, home().p + Vec3(0, 0.01, 0)));
}

TEST_CASE("teleop: reanchor takes the reported hand pose and resumes from it without a jump") {
  TeleopParams params;
  params.position_scale = 0.5;
  TeleopMapping map(params, home());
  map.update(pose(Vec3::Zero()), 0);
  map.update(pose(Vec3(0.1, 0, 0)), 0);

  // The slave reports where the hand really is (e.g. after a reconnect).
  const Pose actual = pose(Vec3(0.2, 0.3, 0.4), axisAngle(0.5, Vec3::UnitY()));
  map.reanchor(actual);
  CHECK(samePosition(map.target().p, actual.p));
  const uint64_t reindexed = map.reindexCount();

  const Pose s1 = pose(Vec3(0.7, -0.1, 0.0), axisAngle(0.2, Vec3::UnitX()));
  const Pose t1 = map.update(s1, 0);
  CHECK(samePosition(t1.p, actual.p));
  CHECK(sameOrientation(t1.q, actual.q));
  CHECK(map.reindexCount() == reindexed + 1);
  const Pose t2 = map.update(pose(s1.p + Vec3(0, 0.02, 0), s1.q), 0);
  CHECK(samePosition(t2.p, actual.p + Vec3(0, 0.01, 0)));
}
