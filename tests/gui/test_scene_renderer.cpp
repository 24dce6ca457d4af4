// The 3D scene renderer, checked on real pixels: it renders into an offscreen framebuffer of a
// hidden OpenGL 3.3 core context (Mesa under Xvfb), and the test looks up the pixels where the
// camera projects known points of the scene. Also the orbit camera's conventions, and (this file
// replaces the global operator new with a counting one) that draw() does not allocate.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <ostream>
#include <string>

#include "counting_new.hpp"
#include "gl_test_context.hpp"
#include "tele/gui/scene_renderer.hpp"

namespace {

using tele::Vec3;
using tele::gui::OrbitCamera;
using tele::gui::SceneRenderer;
using tele::gui::SceneView;

struct Pixel {
  int r = 0, g = 0, b = 0, a = 0;
};
std::ostream& operator<<(std::ostream& os, const Pixel& p) {
  return os << "rgba(" << p.r << ", " << p.g << ", " << p.b << ", " << p.a << ")";
}

int toByte(float v) {
  return static_cast<int>(std::lround(v * 255.0f));
}

bool near(const Pixel& p, const std::array<float, 3>& c, int tolerance = 2) {
  return std::abs(p.r - toByte(c[0])) <= tolerance && std::abs(p.g - toByte(c[1])) <= tolerance &&
         std::abs(p.b - toByte(c[2])) <= tolerance;
}

int distance(const Pixel& p, const Pixel& q) {
  return std::abs(p.r - q.r) + std::abs(p.g - q.g) + std::abs(p.b - q.b);
}

// Lit with Lambert + ambient, a colour keeps its channel ratios: the arm's hue is R:G:B as in
// kArmColour, within a tenth.
bool hasArmHue(const Pixel& p) {
  constexpr auto c = SceneRenderer::kArmColour;
  return p.b > 0 && std::abs(static_cast<double>(p.r) / p.g - c[0] / c[1]) < 0.1 * c[0] / c[1] &&
         std::abs(static_cast<double>(p.g) / p.b - c[1] / c[2]) < 0.1 * c[1] / c[2];
}

bool redDominant(const Pixel& p) {
  return p.r > 60 && p.r > 2 * p.g && p.r > 2 * p.b;
}

// An RGBA8 colour + depth framebuffer object, bound while it lives.
class Fbo {
 public:
  Fbo(int width, int height) {
    glGenFramebuffers(1, &fbo_);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
    glGenRenderbuffers(2, rb_.data());
    glBindRenderbuffer(GL_RENDERBUFFER, rb_[0]);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, rb_[0]);
    glBindRenderbuffer(GL_RENDERBUFFER, rb_[1]);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb_[1]);
    REQUIRE(glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE);
  }
  ~Fbo() {
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glDeleteRenderbuffers(2, rb_.data());
    glDeleteFramebuffers(1, &fbo_);
  }
  Fbo(const Fbo&) = delete;
  Fbo& operator=(const Fbo&) = delete;

  // The whole framebuffer, whatever the scissor state.
  static void clear(float r, float g, float b) {
    glDisable(GL_SCISSOR_TEST);
    glClearColor(r, g, b, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  }
  // GL window coordinates: origin lower left.
  static Pixel pixel(int x, int y) {
    std::array<unsigned char, 4> rgba{};
    glReadPixels(x, y, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
    return {rgba[0], rgba[1], rgba[2], rgba[3]};
  }

 private:
  GLuint fbo_ = 0;
  std::array<GLuint, 2> rb_{};
};

struct Rect {
  int x, y, w, h;
};

// Where the camera puts a base-frame point in a viewport (GL window coordinates).
std::array<int, 2> project(const OrbitCamera& camera, const Vec3& p, const Rect& r) {
  const Eigen::Vector4f clip = camera.projection(static_cast<double>(r.w) / r.h) * camera.view() *
                               Eigen::Vector4f(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                               static_cast<float>(p.z()), 1.0f);
  const float nx = clip.x() / clip.w();
  const float ny = clip.y() / clip.w();
  return {r.x + static_cast<int>(std::floor(0.5f * (nx + 1.0f) * static_cast<float>(r.w))),
          r.y + static_cast<int>(std::floor(0.5f * (ny + 1.0f) * static_cast<float>(r.h)))};
}

Vec3 midpoint(const Vec3& a, const Vec3& b) {
  return 0.5 * (a + b);
}

// A context, a 640x480 offscreen target, the renderer with the standard cell, the default camera
// and the arm at home.
struct SceneFixture {
  static constexpr Rect kFull{0, 0, 640, 480};
  tele::test::GlContext context{kFull.w, kFull.h};
  Fbo fbo{kFull.w, kFull.h};
  tele::ArmGeometry geometry;
  SceneRenderer scene{geometry, tele::WorkCell::standard()};
  OrbitCamera camera;
  SceneView view;

  SceneFixture() {
    view.arm_joints = tele::ArmKinematics(geometry).jointPositions(geometry.q_home);
  }

  // Renders `view` into `r` and reads the pixel where `p` projects.
  Pixel renderAt(const Vec3& p, const Rect& r = kFull) {
    scene.draw(view, camera, r.x, r.y, r.w, r.h);
    const auto xy = project(camera, p, r);
    return Fbo::pixel(xy[0], xy[1]);
  }
  Vec3 upperArmMidpoint() const { return midpoint(view.arm_joints[1], view.arm_joints[2]); }
};

}  // namespace

TEST_CASE("the test context is OpenGL 3.3 core or newer") {
  tele::test::GlContext context(64, 64);
  const auto text = [](GLenum name) {
    return std::string(reinterpret_cast<const char*>(glGetString(name)));
  };
  MESSAGE("GL_VERSION: " << text(GL_VERSION) << ", GL_RENDERER: " << text(GL_RENDERER));
  GLint major = 0, minor = 0, profile = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  glGetIntegerv(GL_CONTEXT_PROFILE_MASK, &profile);
  CHECK(major * 10 + minor >= 33);
  CHECK((profile & GL_CONTEXT_CORE_PROFILE_BIT) != 0);
}

TEST_CASE_FIXTURE(SceneFixture, "the arm is drawn in its colour over the background") {
  const Pixel arm = renderAt(upperArmMidpoint());
  INFO("upper arm pixel " << arm);
  CHECK(hasArmHue(arm));
  // Far off in the top left corner the view looks over the table into the background.
  const Pixel corner = Fbo::pixel(2, kFull.h - 3);
  INFO("corner pixel " << corner);
  CHECK(near(corner, SceneRenderer::kBackground));
}

TEST_CASE_FIXTURE(SceneFixture, "busy tints the arm") {
  const Pixel idle = renderAt(upperArmMidpoint());
  view.busy = true;
  const Pixel busy = renderAt(upperArmMidpoint());
  INFO("idle " << idle << ", busy " << busy);
  CHECK(hasArmHue(idle));
  CHECK_FALSE(hasArmHue(busy));
  CHECK(distance(idle, busy) > 60);
  CHECK_FALSE(near(busy, SceneRenderer::kBackground, 10));
}

TEST_CASE_FIXTURE(SceneFixture, "the contact force is an arrow from the contact point") {
  // On the table in front of the arm, where nothing stands between it and the camera.
  view.show_contact = true;
  view.contact_point = Vec3(0.65, -0.35, 0.0);
  view.force_N = Vec3(0.0, 0.0, 5.0);
  const Vec3 arrow_middle = view.contact_point + 0.5 * view.arrow_m_per_N * view.force_N;
  const Pixel with_force = renderAt(arrow_middle);
  INFO("5 N: " << with_force);
  CHECK(redDominant(with_force));

  view.force_N = Vec3::Zero();
  const Pixel without_force = renderAt(arrow_middle);
  INFO("0 N: " << without_force);
  CHECK_FALSE(redDominant(without_force));
  // Below the 0.05 N threshold neither, even with a long scale.
  view.force_N = Vec3(0.0, 0.0, 0.04);
  view.arrow_m_per_N = 2.5;
  CHECK_FALSE(redDominant(renderAt(arrow_middle)));
}

TEST_CASE_FIXTURE(SceneFixture, "the hand target is a green marker") {
  view.show_target = true;
  view.target = Vec3(0.3, -0.35, 0.1);
  const Pixel target = renderAt(view.target);
  INFO("target " << target);
  CHECK(target.g > 60);
  CHECK(target.g > 2 * target.r);
  CHECK(target.g > 2 * target.b);
}

TEST_CASE_FIXTURE(SceneFixture, "the real arm is a translucent ghost") {
  // The ghost's upper arm 10 cm in front of the VR arm's, on the same line of sight, so that
  // the same pixel shows the ghost over the VR arm, or over what lies behind when the VR arm
  // is moved away. Blending: pixel = a * ghost + (1 - a) * behind, so the difference of the two
  // cases is (1 - a) times the difference of what is behind.
  const Vec3 mid = upperArmMidpoint();
  const Vec3 towards_eye = 0.1 * (camera.eye() - mid).normalized();
  view.real_joints = view.arm_joints;
  for (Vec3& j : view.real_joints) j += towards_eye;
  const std::array<Vec3, 6> home = view.arm_joints;
  std::array<Vec3, 6> away = home;
  for (Vec3& j : away) j += Vec3(0.0, 2.0, 0.0);

  const Pixel arm_behind = renderAt(mid);
  view.arm_joints = away;
  const Pixel nothing_behind = renderAt(mid);
  view.show_real = true;
  const Pixel ghost_over_nothing = renderAt(mid);
  view.arm_joints = home;
  const Pixel ghost_over_arm = renderAt(mid);

  INFO("behind: arm " << arm_behind << ", other " << nothing_behind << "; ghost over them "
                      << ghost_over_arm << ", " << ghost_over_nothing);
  REQUIRE(arm_behind.r - nothing_behind.r > 60);
  const double transmitted = static_cast<double>(ghost_over_arm.r - ghost_over_nothing.r) /
                             (arm_behind.r - nothing_behind.r);
  CHECK(transmitted == doctest::Approx(0.65).epsilon(0.15));
  CHECK(ghost_over_nothing.b > nothing_behind.b + 10);
}

TEST_CASE_FIXTURE(SceneFixture, "draw clears and draws only its rectangle") {
  Fbo::clear(1.0f, 0.0f, 1.0f);
  const Rect r{100, 80, 320, 240};
  const Pixel arm = renderAt(upperArmMidpoint(), r);
  INFO("arm in the rectangle " << arm);
  CHECK(hasArmHue(arm));
  const std::array<float, 3> magenta{1.0f, 0.0f, 1.0f};
  for (const auto& xy : std::array<std::array<int, 2>, 6>{{{r.x - 1, r.y + 100},
                                                           {r.x + r.w, r.y + 100},
                                                           {r.x + 100, r.y - 1},
                                                           {r.x + 100, r.y + r.h},
                                                           {5, 5},
                                                           {kFull.w - 5, kFull.h - 5}}}) {
    const Pixel outside = Fbo::pixel(xy[0], xy[1]);
    INFO("outside at (" << xy[0] << ", " << xy[1] << "): " << outside);
    CHECK(near(outside, magenta, 0));
  }
  const Pixel inside_corner = Fbo::pixel(r.x + 1, r.y + r.h - 2);
  INFO("inside corner " << inside_corner);
  CHECK(near(inside_corner, SceneRenderer::kBackground));
}

TEST_CASE_FIXTURE(SceneFixture, "draw leaves the GL state as it found it") {
  GLuint vao = 0, buffer = 0;
  glGenVertexArrays(1, &vao);
  glGenBuffers(1, &buffer);
  for (const bool on : {false, true}) {
    CAPTURE(on);
    // Blend, depth test, cull face and scissor test each in the state draw() does not leave them
    // in for one of the two rounds.
    const auto set = [](GLenum cap, bool enable) { enable ? glEnable(cap) : glDisable(cap); };
    set(GL_BLEND, on);
    set(GL_DEPTH_TEST, on);
    set(GL_CULL_FACE, on);
    set(GL_SCISSOR_TEST, on);
    glDepthMask(on ? GL_TRUE : GL_FALSE);
    glViewport(1, 2, 30, 40);
    glScissor(3, 4, 50, 60);
    glClearColor(0.25f, 0.5f, 0.75f, 1.0f);
    const GLenum blend_dst = on ? GL_ONE : GL_ZERO;
    glBlendFunc(GL_ONE, blend_dst);
    glDepthFunc(on ? GL_LEQUAL : GL_ALWAYS);
    glCullFace(on ? GL_FRONT : GL_FRONT_AND_BACK);
    glFrontFace(on ? GL_CW : GL_CCW);
    glUseProgram(0);
    glBindVertexArray(on ? vao : 0);
    glBindBuffer(GL_ARRAY_BUFFER, on ? buffer : 0);
    view.show_real = true;
    view.real_joints = view.arm_joints;
    view.show_contact = true;
    view.force_N = Vec3(1.0, 2.0, 3.0);

    scene.draw(view, camera, 10, 20, 300, 200);

    CHECK(glIsEnabled(GL_BLEND) == on);
    CHECK(glIsEnabled(GL_DEPTH_TEST) == on);
    CHECK(glIsEnabled(GL_CULL_FACE) == on);
    CHECK(glIsEnabled(GL_SCISSOR_TEST) == on);
    GLboolean depth_mask = GL_FALSE;
    glGetBooleanv(GL_DEPTH_WRITEMASK, &depth_mask);
    CHECK((depth_mask == GL_TRUE) == on);
    std::array<GLint, 4> box{};
    glGetIntegerv(GL_VIEWPORT, box.data());
    CHECK(box == std::array<GLint, 4>{1, 2, 30, 40});
    glGetIntegerv(GL_SCISSOR_BOX, box.data());
    CHECK(box == std::array<GLint, 4>{3, 4, 50, 60});
    std::array<GLfloat, 4> clear{};
    glGetFloatv(GL_COLOR_CLEAR_VALUE, clear.data());
    CHECK(clear == std::array<GLfloat, 4>{0.25f, 0.5f, 0.75f, 1.0f});
    GLint src = -1, dst = -1, depth_func = -1, cull_mode = -1, front_face = -1;
    glGetIntegerv(GL_BLEND_SRC_RGB, &src);
    glGetIntegerv(GL_BLEND_DST_ALPHA, &dst);
    glGetIntegerv(GL_DEPTH_FUNC, &depth_func);
    glGetIntegerv(GL_CULL_FACE_MODE, &cull_mode);
    glGetIntegerv(GL_FRONT_FACE, &front_face);
    CHECK(src == GL_ONE);
    CHECK(dst == static_cast<GLint>(blend_dst));
    CHECK(depth_func == static_cast<GLint>(on ? GL_LEQUAL : GL_ALWAYS));
    CHECK(cull_mode == static_cast<GLint>(on ? GL_FRONT : GL_FRONT_AND_BACK));
    CHECK(front_face == static_cast<GLint>(on ? GL_CW : GL_CCW));
    GLint program = -1, bound_vao = -1, bound_buffer = -1;
    glGetIntegerv(GL_CURRENT_PROGRAM, &program);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &bound_vao);
    glGetIntegerv(GL_ARRAY_BUFFER_BINDING, &bound_buffer);
    CHECK(program == 0);
    CHECK(bound_vao == static_cast<GLint>(on ? vao : 0));
    CHECK(bound_buffer == static_cast<GLint>(on ? buffer : 0));
    CHECK(glGetError() == GL_NO_ERROR);
  }
  glBindVertexArray(0);
  glDeleteVertexArrays(1, &vao);
  glDeleteBuffers(1, &buffer);
}

TEST_CASE_FIXTURE(SceneFixture, "draw allocates nothing") {
  view.show_real = true;
  view.real_joints = view.arm_joints;
  view.show_target = true;
  view.show_contact = true;
  view.force_N = Vec3(0.0, 0.0, 5.0);
  scene.draw(view, camera, 0, 0, kFull.w, kFull.h);
  const long before = tele::test::newCalls();
  for (int i = 0; i < 5; ++i) scene.draw(view, camera, 0, 0, kFull.w, kFull.h);
  CHECK(tele::test::newCalls() == before);
}

TEST_CASE("OrbitCamera: orthonormal axes, front view at yaw 0, focus at the centre") {
  for (const double yaw : {-2.5, -0.6, 0.0, 1.2, 3.0}) {
    for (const double pitch : {-0.3, 0.0, 0.45, 1.2}) {
      OrbitCamera camera;
      camera.yaw_rad = yaw;
      camera.pitch_rad = pitch;
      CAPTURE(yaw);
      CAPTURE(pitch);
      const Vec3 forward = (camera.focus - camera.eye()).normalized();
      CHECK(camera.right().norm() == doctest::Approx(1.0));
      CHECK(camera.up().norm() == doctest::Approx(1.0));
      CHECK(camera.right().dot(camera.up()) == doctest::Approx(0.0));
      CHECK(camera.right().dot(forward) == doctest::Approx(0.0));
      CHECK(camera.up().dot(forward) == doctest::Approx(0.0));
      CHECK((camera.eye() - camera.focus).norm() == doctest::Approx(camera.distance_m));
      // Right-handed screen: right x up points back at the eye; up never points down.
      CHECK(camera.right().cross(camera.up()).dot(forward) == doctest::Approx(-1.0));
      CHECK(camera.up().z() > 0.0);
      // The focus lands in the middle of the viewport, in front of the camera.
      const Eigen::Vector4f clip =
          camera.projection(1.5) * camera.view() * camera.focus.cast<float>().homogeneous();
      CHECK(clip.w() > 0.0f);
      CHECK(clip.x() / clip.w() == doctest::Approx(0.0).epsilon(1e-5));
      CHECK(clip.y() / clip.w() == doctest::Approx(0.0).epsilon(1e-5));
    }
  }
  OrbitCamera front;
  front.yaw_rad = 0.0;
  CHECK(front.eye().y() < front.focus.y());
  CHECK(front.eye().x() == doctest::Approx(front.focus.x()));
  CHECK(front.right().isApprox(Vec3::UnitX()));
  // A point to the right of the focus (+x) projects right of the centre, one above it higher.
  const Eigen::Matrix4f pv = front.projection(1.0) * front.view();
  const Eigen::Vector4f to_right =
      pv * (front.focus + 0.1 * Vec3::UnitX()).cast<float>().homogeneous();
  const Eigen::Vector4f above =
      pv * (front.focus + 0.1 * Vec3::UnitZ()).cast<float>().homogeneous();
  CHECK(to_right.x() / to_right.w() > 0.01f);
  CHECK(above.y() / above.w() > 0.01f);
}
