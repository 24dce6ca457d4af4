// The simulated pan/tilt/zoom camera: it renders every resolution, the image follows the arm,
// zoom, pan and tilt the way a camera does, follow-hand keeps the hand centred, the output is
// deterministic for a seed, and capture() never allocates.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "rt_guard.hpp"
#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"

namespace {

using tele::ArmState;
using tele::Pose;
using tele::Vec3;

constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr int64_t kFrameNs = 33'333'333;

// An arm whose joints the test sets; the state's poses follow from forward kinematics.
class FakeArm final : public tele::RobotArm {
 public:
  FakeArm() : kin_(tele::ArmGeometry{}) { setJoints(tele::ArmGeometry{}.q_home); }

  tele::CommandResult commandHandPose(const Pose&, int64_t) noexcept override {
    return tele::CommandResult::kAccepted;
  }
  tele::DeviceStatus update(int64_t) noexcept override { return tele::DeviceStatus::kOk; }
  void hold(int64_t) noexcept override {}
  [[nodiscard]] const ArmState& state() const noexcept override { return s_; }
  [[nodiscard]] Pose homePose() const noexcept override {
    return kin_.forward(tele::ArmGeometry{}.q_home);
  }

  void setJoints(const tele::JointVector& q) {
    s_.q = q;
    s_.X_base_hand = kin_.forward(q);
    s_.X_base_sensor = kin_.sensorPose(q);
  }
  // Puts the hand at p_base, pointing down; false when out of reach.
  bool moveHandTo(const Vec3& p_base) {
    Pose X = homePose();
    X.p = p_base;
    tele::JointVector q;
    if (!kin_.inverse(X, s_.q, q)) return false;
    setJoints(q);
    return true;
  }
  [[nodiscard]] const tele::ArmKinematics& kinematics() const { return kin_; }

 private:
  tele::ArmKinematics kin_;
  ArmState s_;
};

struct Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;

  Image(int w, int h) : width(w), height(h), rgb(static_cast<size_t>(w) * h * 3) {}
  [[nodiscard]] tele::RgbImageView view() { return {rgb.data(), width, height, width * 3}; }
  [[nodiscard]] const uint8_t* px(int x, int y) const {
    return rgb.data() + (static_cast<size_t>(y) * width + x) * 3;
  }
};

tele::SimCameraParams params(int width = 640, int height = 480, double noise = 0.0) {
  tele::SimCameraParams p;
  p.format.width = width;
  p.format.height = height;
  p.noise_sigma = noise;
  return p;
}

// The standard cell's blue box, whatever its shading: blue well above red and green (nothing
// else in the scene is blue).
bool isBoxPixel(const uint8_t* p) {
  return p[2] >= p[0] + 35 && p[2] >= p[1] + 20;
}

struct Blob {
  int pixels = 0;
  double u = 0.0;  // centroid (pixel centres)
  double v = 0.0;
};

Blob boxBlob(const Image& img) {
  Blob b;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      if (!isBoxPixel(img.px(x, y))) continue;
      ++b.pixels;
      b.u += x + 0.5;
      b.v += y + 0.5;
    }
  }
  if (b.pixels > 0) {
    b.u /= b.pixels;
    b.v /= b.pixels;
  }
  return b;
}

int differingPixels(const Image& a, const Image& b) {
  int n = 0;
  for (size_t i = 0; i < a.rgb.size(); i += 3) {
    if (a.rgb[i] != b.rgb[i] || a.rgb[i + 1] != b.rgb[i + 1] || a.rgb[i + 2] != b.rgb[i + 2]) ++n;
  }
  return n;
}

const Vec3 kBoxCenter(0.45, -0.15, 0.03);

}  // namespace

TEST_CASE("sim camera: every standard resolution renders a detailed image") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  for (const auto& res : tele::SimCamera::kStandardResolutions) {
    CAPTURE(res[0]);
    CAPTURE(res[1]);
    tele::SimCamera cam(arm, cell, params(res[0], res[1], 2.0));
    CHECK(cam.format().width == res[0]);
    CHECK(cam.format().height == res[1]);
    Image img(res[0], res[1]);
    const tele::CaptureResult r = cam.capture(kFrameNs, img.view());
    REQUIRE(r.ok);
    CHECK(r.capture_ns == kFrameNs);
    CHECK(r.sequence == 1);
    CHECK(cam.capture(2 * kFrameNs, img.view()).sequence == 2);
    // Natural detail: the luminance varies well beyond the noise, the box is in view, and
    // nothing is left at the clear colour (the room is closed and the faces leave no cracks).
    double sum = 0.0, sum2 = 0.0;
    for (const uint8_t c : img.rgb) {
      sum += c;
      sum2 += static_cast<double>(c) * c;
    }
    const double n = static_cast<double>(img.rgb.size());
    const double sd = std::sqrt(sum2 / n - (sum / n) * (sum / n));
    CHECK(sd > 20.0);
    const Blob box = boxBlob(img);
    CHECK(box.pixels > res[0] * res[1] / 200);
  }
}

TEST_CASE("sim camera: no pixel is left unpainted") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  Image img(640, 480);
  // Clear-colour pixels (90, 90, 90) would be cracks; the walls' shading never lands exactly
  // there in all three channels over many pixels. Look around the room.
  for (const double pan : {0.0, 60.0, -60.0, 120.0, 170.0}) {
    for (const double tilt : {-30.0, 0.0, 40.0}) {
      cam.setPanTilt(pan * kDeg, tilt * kDeg);
      REQUIRE(cam.capture(0, img.view()).ok);
      int grey = 0;
      for (size_t i = 0; i < img.rgb.size(); i += 3) {
        if (img.rgb[i] == 90 && img.rgb[i + 1] == 90 && img.rgb[i + 2] == 90) ++grey;
      }
      CAPTURE(pan);
      CAPTURE(tilt);
      CHECK(grey < 20);
    }
  }
}

TEST_CASE("sim camera: capture refuses a buffer that does not match the format") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480));
  Image small(320, 240);
  CHECK_FALSE(cam.capture(0, small.view()).ok);
  Image img(640, 480);
  tele::RgbImageView v = img.view();
  v.stride_bytes = 100;
  CHECK_FALSE(cam.capture(0, v).ok);
  v = img.view();
  v.data = nullptr;
  CHECK_FALSE(cam.capture(0, v).ok);
  CHECK(cam.capture(0, img.view()).ok);
  // A wider stride is fine; the padding is left alone.
  std::vector<uint8_t> padded(static_cast<size_t>(640 * 3 + 16) * 480, 7);
  REQUIRE(cam.capture(0, {padded.data(), 640, 480, 640 * 3 + 16}).ok);
  CHECK(padded[640 * 3] == 7);
  CHECK(padded[640 * 3 + 15] == 7);
}

TEST_CASE("sim camera: bad parameters are refused at construction") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  CHECK_THROWS_AS(tele::SimCamera(arm, cell, params(8, 8)), tele::DeviceError);
  CHECK_THROWS_AS(tele::SimCamera(arm, cell, params(8000, 480)), tele::DeviceError);
  tele::SimCameraParams p = params();
  p.zoom_step = 1.0;
  CHECK_THROWS_AS(tele::SimCamera(arm, cell, p), tele::DeviceError);
  p = params();
  p.hfov_min_rad = 1.0;
  p.hfov_max_rad = 0.5;
  CHECK_THROWS_AS(tele::SimCamera(arm, cell, p), tele::DeviceError);
  p = params();
  p.p_look_at_base = p.p_mount_base;
  CHECK_THROWS_AS(tele::SimCamera(arm, cell, p), tele::DeviceError);
}

TEST_CASE("sim camera: the image changes when the arm moves, and only then") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  Image a(640, 480), b(640, 480), c(640, 480);
  REQUIRE(cam.capture(0, a.view()).ok);
  REQUIRE(cam.capture(kFrameNs, b.view()).ok);
  CHECK(differingPixels(a, b) == 0);  // no noise, nothing moved: the same picture

  tele::JointVector q = arm.state().q;
  q[0] += 0.3;  // swing the arm about its base
  arm.setJoints(q);
  REQUIRE(cam.capture(2 * kFrameNs, c.view()).ok);
  CHECK(differingPixels(a, c) > 640 * 480 / 50);

  // The drawn joint positions are the arm's: the flange and tool point from ArmKinematics, the
  // wrist centre wrist_to_flange_m behind the flange.
  const tele::ArmGeometry g;
  const std::array<Vec3, 6>& j = cam.jointPositions();
  const Pose X_sensor = arm.kinematics().sensorPose(q);
  CHECK((j[0] - Vec3::Zero()).norm() < 1e-12);
  CHECK((j[1] - Vec3(0, 0, g.base_height_m)).norm() < 1e-12);
  CHECK((j[2] - j[1]).norm() == doctest::Approx(g.upper_arm_m));
  CHECK((j[3] - (X_sensor.p - g.wrist_to_flange_m * (X_sensor.q * Vec3::UnitZ()))).norm() < 1e-9);
  CHECK((j[4] - X_sensor.p).norm() < 1e-12);
  CHECK((j[5] - arm.kinematics().forward(q).p).norm() < 1e-12);
}

TEST_CASE("sim camera: the renderer and project() agree") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  Image img(640, 480);
  REQUIRE(cam.capture(0, img.view()).ok);
  // The centre of the box's top face lands on a box pixel, and so do points near its corners.
  for (const Vec3& d : {Vec3(0, 0, 0), Vec3(0.04, 0.04, 0), Vec3(-0.04, 0.04, 0),
                        Vec3(0.04, -0.04, 0), Vec3(-0.04, -0.04, 0)}) {
    double u = 0, v = 0;
    REQUIRE(cam.project(Vec3(0.45, -0.15, 0.06) + d, u, v));
    const int x = static_cast<int>(u), y = static_cast<int>(v);
    REQUIRE(x >= 0);
    REQUIRE(x < 640);
    REQUIRE(y >= 0);
    REQUIRE(y < 480);
    CAPTURE(d.transpose());
    CHECK(isBoxPixel(img.px(x, y)));
  }
  // The look-at point projects to the image centre at pan = tilt = 0.
  double u = 0, v = 0;
  REQUIRE(cam.project(tele::SimCameraParams{}.p_look_at_base, u, v));
  CHECK(u == doctest::Approx(320.0).epsilon(1e-9));
  CHECK(v == doctest::Approx(240.0).epsilon(1e-9));
  CHECK_FALSE(cam.project(tele::SimCameraParams{}.p_mount_base - Vec3(-1, -1, 0), u, v));
}

TEST_CASE("sim camera: zooming in makes the box cover more pixels") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  // Aim at the box so that zooming keeps it in view.
  double pan = 0, tilt = 0;
  cam.aimAt(kBoxCenter, pan, tilt);
  cam.setPanTilt(pan, tilt);
  Image img(640, 480);

  cam.setHfov(60 * kDeg);
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob wide = boxBlob(img);
  cam.zoomSteps(+5);  // 60° / 1.15^5 = 29.8°
  CHECK(cam.state().hfov_rad == doctest::Approx(60 * kDeg / std::pow(1.15, 5)));
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob tele_view = boxBlob(img);
  // Pixel area grows with the square of the focal length: (tan 30° / tan 14.9°)^2 = 4.2.
  const double expected = std::pow(std::tan(30 * kDeg) / std::tan(0.5 * cam.state().hfov_rad), 2);
  CHECK(tele_view.pixels > 0.8 * expected * wide.pixels);
  CHECK(tele_view.pixels < 1.2 * expected * wide.pixels);
  // The aimed-at box stays near the centre.
  CHECK(std::abs(tele_view.u - 320) < 40);
  CHECK(std::abs(tele_view.v - 240) < 40);

  cam.zoomSteps(-3);
  REQUIRE(cam.capture(0, img.view()).ok);
  CHECK(boxBlob(img).pixels < tele_view.pixels);
  // Limits.
  cam.zoomSteps(+100);
  CHECK(cam.state().hfov_rad == doctest::Approx(tele::SimCameraParams{}.hfov_min_rad));
  cam.zoomSteps(-100);
  CHECK(cam.state().hfov_rad == doctest::Approx(tele::SimCameraParams{}.hfov_max_rad));
}

TEST_CASE("sim camera: panning and tilting shift the scene the opposite way") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  Image img(640, 480);
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob home = boxBlob(img);
  REQUIRE(home.pixels > 100);

  // Pan left (positive steps): the scene moves right in the image, as project() predicts.
  cam.panTiltSteps(+3, 0);
  CHECK(cam.state().pan_rad == doctest::Approx(3 * tele::SimCameraParams{}.pan_step_rad));
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob left = boxBlob(img);
  CHECK(left.u > home.u + 30);
  CHECK(std::abs(left.v - home.v) < 15);
  double u = 0, v = 0;
  REQUIRE(cam.project(kBoxCenter, u, v));
  CHECK(std::abs(u - left.u) < 10);

  // Pan right: the scene moves left.
  cam.panTiltSteps(-6, 0);
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob right = boxBlob(img);
  CHECK(right.u < home.u - 30);

  // Tilt up: the scene moves down.
  cam.setPanTilt(0.0, 4 * kDeg);
  REQUIRE(cam.capture(0, img.view()).ok);
  const Blob up = boxBlob(img);
  CHECK(up.v > home.v + 30);
  CHECK(std::abs(up.u - home.u) < 15);

  // Limits, and non-finite requests change nothing.
  cam.setPanTilt(10.0, 10.0);
  CHECK(cam.state().pan_rad == doctest::Approx(tele::SimCameraParams{}.pan_limit_rad));
  CHECK(cam.state().tilt_rad <= tele::SimCameraParams{}.tilt_max_rad);
  cam.setPanTilt(0.1, 0.1);
  cam.setPanTilt(std::nan(""), std::nan(""));
  CHECK(cam.state().pan_rad == doctest::Approx(0.1));
  CHECK(cam.state().tilt_rad == doctest::Approx(0.1));
}

TEST_CASE("sim camera: follow-hand keeps the moving hand near the image centre") {
  tele::SimArm arm{tele::SimArmParams{}};
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(640, 480, 0.0));
  Image img(640, 480);
  const tele::SimCameraParams p;

  // Start looking away; switch follow on; it turns towards the hand at the rate limit.
  cam.setPanTilt(20 * kDeg, -10 * kDeg);
  cam.setFollowHand(true);
  CHECK(cam.state().follow_hand);
  int64_t t = 0;
  cam.capture(t, img.view());
  double prev_pan = cam.state().pan_rad, prev_tilt = cam.state().tilt_rad;
  const double max_step = p.follow_rate_rad_per_s * 1e-9 * kFrameNs + 1e-12;
  for (int i = 0; i < 30; ++i) {
    t += kFrameNs;
    arm.update(t);
    cam.capture(t, img.view());
    CHECK(std::abs(cam.state().pan_rad - prev_pan) <= max_step);
    CHECK(std::abs(cam.state().tilt_rad - prev_tilt) <= max_step);
    prev_pan = cam.state().pan_rad;
    prev_tilt = cam.state().tilt_rad;
  }
  auto handOffset = [&] {
    double u = 0, v = 0;
    REQUIRE(cam.project(arm.state().X_base_hand.p, u, v));
    return std::hypot(u - 320.0, v - 240.0);
  };
  CHECK(handOffset() < 5.0);

  // Move the hand 25 cm sideways and 10 cm up: the camera keeps it near the centre throughout.
  Pose target = arm.homePose();
  target.p += Vec3(-0.1, 0.25, 0.1);
  REQUIRE(arm.commandHandPose(target, t) == tele::CommandResult::kAccepted);
  double worst = 0.0;
  for (int i = 0; i < 400 && (arm.state().moving || i < 10); ++i) {
    t += kFrameNs;
    arm.update(t);
    cam.capture(t, img.view());
    worst = std::max(worst, handOffset());
  }
  CHECK_FALSE(arm.state().moving);
  CHECK(worst < 0.1 * 640);
  for (int i = 0; i < 10; ++i) {
    t += kFrameNs;
    cam.capture(t, img.view());
  }
  CHECK(handOffset() < 5.0);

  // Without follow the hand leaves the centre when it moves; a manual move ends follow.
  cam.panTiltSteps(1, 0);
  CHECK_FALSE(cam.state().follow_hand);
  target.p += Vec3(0.0, -0.3, 0.0);
  REQUIRE(arm.commandHandPose(target, t) == tele::CommandResult::kAccepted);
  for (int i = 0; i < 400 && arm.state().moving; ++i) {
    t += kFrameNs;
    arm.update(t);
    cam.capture(t, img.view());
  }
  CHECK(handOffset() > 0.1 * 640);
}

TEST_CASE("sim camera: the output is deterministic for a seed, the noise varies per frame") {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera a(arm, cell, params(640, 480, 2.0));
  tele::SimCamera b(arm, cell, params(640, 480, 2.0));
  tele::SimCameraParams other = params(640, 480, 2.0);
  other.seed = 99;
  tele::SimCamera c(arm, cell, other);
  tele::SimCamera clean(arm, cell, params(640, 480, 0.0));
  Image ia(640, 480), ib(640, 480), ic(640, 480), prev(640, 480), ref(640, 480);
  REQUIRE(clean.capture(0, ref.view()).ok);
  for (int i = 0; i < 3; ++i) {
    REQUIRE(a.capture(i * kFrameNs, ia.view()).ok);
    REQUIRE(b.capture(i * kFrameNs, ib.view()).ok);
    REQUIRE(c.capture(i * kFrameNs, ic.view()).ok);
    CHECK(ia.rgb == ib.rgb);
    CHECK(ia.rgb != ic.rgb);
    if (i > 0) CHECK(ia.rgb != prev.rgb);  // fresh noise every frame
    prev.rgb = ia.rgb;
    // The noise is small: its standard deviation about the clean image is near noise_sigma.
    double se = 0.0;
    for (size_t k = 0; k < ia.rgb.size(); ++k) {
      const double d = static_cast<double>(ia.rgb[k]) - ref.rgb[k];
      se += d * d;
    }
    const double sd = std::sqrt(se / static_cast<double>(ia.rgb.size()));
    CHECK(sd > 1.5);
    CHECK(sd < 2.5);
  }
}

TEST_CASE("sim camera: capture and the controls do not allocate" *
          doctest::skip(!tele::test::kRtGuardCompiled) *
          doctest::description("needs the rt guard; compiled out under ASan/TSan")) {
  if (!tele::test::rtGuardActive()) {
    MESSAGE(std::string(tele::test::rtGuardStatus()));
    return;
  }
  tele::SimArm arm{tele::SimArmParams{}};
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(1280, 720, 2.0));
  Image img(1280, 720);
  REQUIRE(cam.capture(0, img.view()).ok);  // warm-up
  Pose target = arm.homePose();
  target.p += Vec3(0.05, 0.05, 0.0);
  REQUIRE(arm.commandHandPose(target, 0) == tele::CommandResult::kAccepted);
  tele::test::rtGuardReset();
  {
    tele::test::RtSection rt;
    for (int i = 1; i <= 5; ++i) {
      arm.update(i * kFrameNs);
      cam.zoomSteps(i % 2 == 0 ? 1 : -1);
      cam.panTiltSteps(1, -1);
      cam.setFollowHand(i > 2);
      (void)cam.capture(i * kFrameNs, img.view());
    }
  }
  const tele::test::RtGuardCounts n = tele::test::rtGuardCounts();
  CHECK(n.alloc == 0);
  CHECK(n.dealloc == 0);
  CHECK(n.lock == 0);
  CHECK(n.total() == 0);
}

TEST_CASE("sim camera: a 1280x720 frame renders in far less than a second" *
          doctest::description("timing: a bound on a pathological slowdown only; the benchmark "
                               "has the real figures")) {
  FakeArm arm;
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera cam(arm, cell, params(1280, 720, 2.0));
  Image img(1280, 720);
  REQUIRE(cam.capture(0, img.view()).ok);
  // Best of 10. Optimised builds take a few ms, well within the 30 fps frame period; the bound
  // is ten frame periods, so that a busy shared machine does not fail it for nothing, and it
  // still catches a render that has become orders of magnitude slower.
  int64_t best_ns = INT64_MAX;
  for (int i = 1; i <= 10; ++i) {
    const int64_t t0 = tele::nowNs();
    REQUIRE(cam.capture(i * kFrameNs, img.view()).ok);
    best_ns = std::min(best_ns, tele::nowNs() - t0);
  }
  MESSAGE("best 1280x720 render: " << tele::nsToMs(best_ns) << " ms");
#if defined(__OPTIMIZE__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  CHECK(best_ns < 10 * kFrameNs);
#endif
}
