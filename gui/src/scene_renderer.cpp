#include "tele/gui/scene_renderer.hpp"

#include <epoxy/gl.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "tele/core/error.hpp"

namespace tele::gui {
namespace {

using Mat4 = Eigen::Matrix4f;
using Vec3f = Eigen::Vector3f;
using Rgba = std::array<float, 4>;

constexpr double kNearM = 0.05;
constexpr double kFarM = 20.0;
constexpr float kTwoPi = 6.28318530717958647692f;

// Link radii for the default arm (0.6 m reach), base->shoulder ... flange->tool point; scaled with
// the arm's reach so a bigger arm looks as sturdy.
constexpr std::array<float, 5> kLinkRadiusM{0.045f, 0.035f, 0.03f, 0.025f, 0.02f};
constexpr float kDefaultReachM = 0.6f;

constexpr Rgba kTableColour{0.45f, 0.33f, 0.22f, 1.0f};
constexpr Rgba kBoxColour{0.25f, 0.42f, 0.72f, 1.0f};
constexpr Rgba kBusyArmColour{0.55f, 0.58f, 0.65f, 1.0f};
constexpr Rgba kGhostColour{0.6f, 0.85f, 0.9f, 0.35f};
constexpr Rgba kTargetColour{0.2f, 0.85f, 0.3f, 1.0f};
constexpr Rgba kContactColour{0.95f, 0.85f, 0.3f, 1.0f};

Rgba opaque(const std::array<float, 3>& c) {
  return {c[0], c[1], c[2], 1.0f};
}

const char* const kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
uniform mat4 u_mvp;
uniform mat3 u_normal;
out vec3 v_normal;
void main() {
  v_normal = u_normal * a_normal;
  gl_Position = u_mvp * vec4(a_position, 1.0);
}
)";

// Lambert + ambient with a fixed light from above, in front and to the left of the cell.
const char* const kFragmentShader = R"(#version 330 core
in vec3 v_normal;
uniform vec4 u_colour;
out vec4 frag_colour;
const vec3 kLight = normalize(vec3(-0.3, -0.5, 0.8));
void main() {
  float lambert = max(dot(normalize(v_normal), kLight), 0.0);
  frag_colour = vec4(u_colour.rgb * (0.35 + 0.65 * lambert), u_colour.a);
}
)";

GLuint compileShader(GLenum type, const char* source) {
  const GLuint shader = glCreateShader(type);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok == GL_TRUE) return shader;
  GLint length = 0;
  glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(std::max(length, 1)), '\0');
  glGetShaderInfoLog(shader, length, nullptr, log.data());
  glDeleteShader(shader);
  throw Error(std::string("scene renderer: ") + (type == GL_VERTEX_SHADER ? "vertex" : "fragment") +
              " shader failed to compile: " + log.c_str());
}

GLuint linkProgram() {
  const GLuint vs = compileShader(GL_VERTEX_SHADER, kVertexShader);
  GLuint fs = 0;
  try {
    fs = compileShader(GL_FRAGMENT_SHADER, kFragmentShader);
  } catch (...) {
    glDeleteShader(vs);
    throw;
  }
  const GLuint program = glCreateProgram();
  glAttachShader(program, vs);
  glAttachShader(program, fs);
  glLinkProgram(program);
  // The program keeps the compiled code; the shader objects are no longer needed.
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = GL_FALSE;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (ok == GL_TRUE) return program;
  GLint length = 0;
  glGetProgramiv(program, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(std::max(length, 1)), '\0');
  glGetProgramInfoLog(program, length, nullptr, log.data());
  glDeleteProgram(program);
  throw Error(std::string("scene renderer: shader program failed to link: ") + log.c_str());
}

// Interleaved triangle soup: position, normal.
using Vertices = std::vector<float>;

void addVertex(Vertices& v, const Vec3f& p, const Vec3f& n) {
  v.insert(v.end(), {p.x(), p.y(), p.z(), n.x(), n.y(), n.z()});
}

void addQuad(Vertices& v, const std::array<Vec3f, 4>& p, const std::array<Vec3f, 4>& n) {
  for (const int i : {0, 1, 2, 0, 2, 3}) addVertex(v, p[i], n[i]);
}

// The cube [-1, 1]^3, so that a box's model matrix scales by its half extents.
Vertices cubeMesh() {
  Vertices v;
  for (int axis = 0; axis < 3; ++axis) {
    for (const float sign : {-1.0f, 1.0f}) {
      const Vec3f n = sign * Vec3f::Unit(axis);
      const Vec3f a = Vec3f::Unit((axis + 1) % 3);
      const Vec3f b = Vec3f::Unit((axis + 2) % 3);
      addQuad(v, {n - a - b, n + a - b, n + a + b, n - a + b}, {n, n, n, n});
    }
  }
  return v;
}

// Radius 1, from z = 0 to z = 1 (a cylinder) or to an apex at z = 1 (a cone), with its caps.
Vertices roundMesh(bool cone) {
  constexpr int kSegments = 24;
  Vertices v;
  const Vec3f down = -Vec3f::UnitZ();
  const Vec3f top_centre = Vec3f::UnitZ();
  for (int k = 0; k < kSegments; ++k) {
    const float a0 = kTwoPi * static_cast<float>(k) / kSegments;
    const float a1 = kTwoPi * static_cast<float>(k + 1) / kSegments;
    const Vec3f r0(std::cos(a0), std::sin(a0), 0.0f);
    const Vec3f r1(std::cos(a1), std::sin(a1), 0.0f);
    if (cone) {
      // A cone of radius 1 and height 1 has side normals at 45 degrees.
      const Vec3f n0 = (r0 + Vec3f::UnitZ()).normalized();
      const Vec3f n1 = (r1 + Vec3f::UnitZ()).normalized();
      addVertex(v, r0, n0);
      addVertex(v, r1, n1);
      addVertex(v, top_centre, (n0 + n1).normalized());
    } else {
      addQuad(v, {r0, r1, r1 + top_centre, r0 + top_centre}, {r0, r1, r1, r0});
      addVertex(v, top_centre, Vec3f::UnitZ());
      addVertex(v, r0 + top_centre, Vec3f::UnitZ());
      addVertex(v, r1 + top_centre, Vec3f::UnitZ());
    }
    addVertex(v, Vec3f::Zero(), down);
    addVertex(v, r1, down);
    addVertex(v, r0, down);
  }
  return v;
}

// A low-poly unit sphere (latitude/longitude bands).
Vertices sphereMesh() {
  constexpr int kStacks = 8;
  constexpr int kSlices = 12;
  const auto point = [](int stack, int slice) {
    const float theta = kTwoPi * 0.5f * static_cast<float>(stack) / kStacks;
    const float phi = kTwoPi * static_cast<float>(slice) / kSlices;
    return Vec3f(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
  };
  Vertices v;
  for (int i = 0; i < kStacks; ++i) {
    for (int j = 0; j < kSlices; ++j) {
      const std::array<Vec3f, 4> p{point(i, j), point(i + 1, j), point(i + 1, j + 1),
                                   point(i, j + 1)};
      addQuad(v, p, p);
    }
  }
  return v;
}

struct Mesh {
  GLuint vao = 0;
  GLuint vbo = 0;
  GLsizei count = 0;
};

Mesh upload(const Vertices& v) {
  Mesh m;
  m.count = static_cast<GLsizei>(v.size() / 6);
  glGenVertexArrays(1, &m.vao);
  glGenBuffers(1, &m.vbo);
  glBindVertexArray(m.vao);
  glBindBuffer(GL_ARRAY_BUFFER, m.vbo);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(v.size() * sizeof(float)), v.data(),
               GL_STATIC_DRAW);
  constexpr GLsizei kStride = 6 * sizeof(float);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, kStride, nullptr);
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, kStride,
                        reinterpret_cast<const void*>(3 * sizeof(float)));
  return m;
}

Mat4 scaledAt(const Vec3& centre, const Vec3f& scale) {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = scale.asDiagonal();
  m.topRightCorner<3, 1>() = centre.cast<float>();
  return m;
}

// Maps the unit cylinder/cone (z from 0 to 1) onto `length` along unit `dir` from `from`.
Mat4 along(const Vec3f& from, const Vec3f& dir, float length, float radius) {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = Eigen::Quaternionf::FromTwoVectors(Vec3f::UnitZ(), dir) *
                            Vec3f(radius, radius, length).asDiagonal();
  m.topRightCorner<3, 1>() = from;
  return m;
}

// The GL state draw() changes, saved on entry and put back on exit.
struct SavedState {
  GLboolean blend, depth_test, cull_face, scissor_test, depth_mask;
  GLint program, vao, depth_func, blend_src_rgb, blend_dst_rgb, blend_src_alpha, blend_dst_alpha;
  std::array<GLint, 4> viewport, scissor;
  std::array<GLfloat, 4> clear_colour;

  SavedState() {
    blend = glIsEnabled(GL_BLEND);
    depth_test = glIsEnabled(GL_DEPTH_TEST);
    cull_face = glIsEnabled(GL_CULL_FACE);
    scissor_test = glIsEnabled(GL_SCISSOR_TEST);
    glGetBooleanv(GL_DEPTH_WRITEMASK, &depth_mask);
    glGetIntegerv(GL_CURRENT_PROGRAM, &program);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &vao);
    glGetIntegerv(GL_DEPTH_FUNC, &depth_func);
    glGetIntegerv(GL_BLEND_SRC_RGB, &blend_src_rgb);
    glGetIntegerv(GL_BLEND_DST_RGB, &blend_dst_rgb);
    glGetIntegerv(GL_BLEND_SRC_ALPHA, &blend_src_alpha);
    glGetIntegerv(GL_BLEND_DST_ALPHA, &blend_dst_alpha);
    glGetIntegerv(GL_VIEWPORT, viewport.data());
    glGetIntegerv(GL_SCISSOR_BOX, scissor.data());
    glGetFloatv(GL_COLOR_CLEAR_VALUE, clear_colour.data());
  }

  void restore() const {
    const auto set = [](GLenum cap, GLboolean on) {
      on == GL_TRUE ? glEnable(cap) : glDisable(cap);
    };
    set(GL_BLEND, blend);
    set(GL_DEPTH_TEST, depth_test);
    set(GL_CULL_FACE, cull_face);
    set(GL_SCISSOR_TEST, scissor_test);
    glDepthMask(depth_mask);
    glUseProgram(static_cast<GLuint>(program));
    glBindVertexArray(static_cast<GLuint>(vao));
    glDepthFunc(static_cast<GLenum>(depth_func));
    glBlendFuncSeparate(static_cast<GLenum>(blend_src_rgb), static_cast<GLenum>(blend_dst_rgb),
                        static_cast<GLenum>(blend_src_alpha), static_cast<GLenum>(blend_dst_alpha));
    glViewport(viewport[0], viewport[1], viewport[2], viewport[3]);
    glScissor(scissor[0], scissor[1], scissor[2], scissor[3]);
    glClearColor(clear_colour[0], clear_colour[1], clear_colour[2], clear_colour[3]);
  }
};

}  // namespace

struct SceneRenderer::Impl {
  struct Solid {
    Mat4 model;
    Rgba colour;
  };

  GLuint program = 0;
  GLint u_mvp = -1;
  GLint u_normal = -1;
  GLint u_colour = -1;
  Mesh cube, cylinder, cone, sphere;
  std::vector<Solid> boxes;
  std::array<float, 5> link_radius_m{};
  Mat4 view_projection = Mat4::Identity();

  void drawMesh(const Mesh& mesh, const Mat4& model, const Rgba& colour) const {
    const Mat4 mvp = view_projection * model;
    // Normals go through the inverse transpose, as the cylinders scale non-uniformly.
    const Eigen::Matrix3f linear = model.topLeftCorner<3, 3>();
    const Eigen::Matrix3f normal = linear.inverse().transpose();
    glUniformMatrix4fv(u_mvp, 1, GL_FALSE, mvp.data());
    glUniformMatrix3fv(u_normal, 1, GL_FALSE, normal.data());
    glUniform4f(u_colour, colour[0], colour[1], colour[2], colour[3]);
    glBindVertexArray(mesh.vao);
    glDrawArrays(GL_TRIANGLES, 0, mesh.count);
  }

  void drawSphere(const Vec3& centre, float radius, const Rgba& colour) const {
    drawMesh(sphere, scaledAt(centre, Vec3f::Constant(radius)), colour);
  }

  // Links as cylinders between consecutive points, a sphere at each joint and at the tool point.
  void drawArm(const std::array<Vec3, 6>& joints, const Rgba& colour) const {
    for (size_t i = 0; i + 1 < joints.size(); ++i) {
      const Vec3f from = joints[i].cast<float>();
      const Vec3f d = joints[i + 1].cast<float>() - from;
      const float length = d.norm();
      if (length > 1e-6f)
        drawMesh(cylinder, along(from, d / length, length, link_radius_m[i]), colour);
      drawSphere(joints[i + 1], 1.15f * link_radius_m[i], colour);
    }
  }

  // Shaft and cone head from `point` along `force_N`, |force_N| * m_per_N long.
  void drawArrow(const Vec3& point, const Vec3& force_N, double m_per_N) const {
    const double magnitude = force_N.norm();
    const auto length = static_cast<float>(magnitude * m_per_N);
    if (magnitude < 0.05 || length <= 1e-6f) return;
    const Vec3f from = point.cast<float>();
    const Vec3f dir = (force_N / magnitude).cast<float>();
    const float head = std::min(0.3f * length, 0.03f);
    const Rgba colour = opaque(kForceColour);
    drawMesh(cylinder, along(from, dir, length - head, 0.007f), colour);
    drawMesh(cone, along(from + (length - head) * dir, dir, head, 0.016f), colour);
  }
};

SceneRenderer::SceneRenderer(const ArmGeometry& geometry, const WorkCell& cell)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.program = linkProgram();
  s.u_mvp = glGetUniformLocation(s.program, "u_mvp");
  s.u_normal = glGetUniformLocation(s.program, "u_normal");
  s.u_colour = glGetUniformLocation(s.program, "u_colour");

  // Meshes once, into their own VAOs; leave no VAO or buffer bound behind.
  GLint vao = 0;
  GLint array_buffer = 0;
  glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &vao);
  glGetIntegerv(GL_ARRAY_BUFFER_BINDING, &array_buffer);
  s.cube = upload(cubeMesh());
  s.cylinder = upload(roundMesh(false));
  s.cone = upload(roundMesh(true));
  s.sphere = upload(sphereMesh());
  glBindVertexArray(static_cast<GLuint>(vao));
  glBindBuffer(GL_ARRAY_BUFFER, static_cast<GLuint>(array_buffer));

  // The cell does not move: its model matrices are computed here.
  for (const Box& box : cell.boxes) {
    s.boxes.push_back({scaledAt(box.center_base, box.half_extents_m.cast<float>()),
                       box.name == "table" ? kTableColour : kBoxColour});
  }
  const auto reach = static_cast<float>(geometry.upper_arm_m + geometry.forearm_m);
  for (size_t i = 0; i < kLinkRadiusM.size(); ++i) {
    s.link_radius_m[i] = kLinkRadiusM[i] * reach / kDefaultReachM;
  }
}

SceneRenderer::~SceneRenderer() {
  for (const Mesh* m : {&impl_->cube, &impl_->cylinder, &impl_->cone, &impl_->sphere}) {
    glDeleteVertexArrays(1, &m->vao);
    glDeleteBuffers(1, &m->vbo);
  }
  glDeleteProgram(impl_->program);
}

void SceneRenderer::draw(const SceneView& view, const OrbitCamera& camera, int x, int y, int w,
                         int h) {
  if (w <= 0 || h <= 0) return;
  const SavedState saved;
  Impl& s = *impl_;

  // Clear only our rectangle: the scissor bounds glClear, the viewport bounds the drawing.
  glEnable(GL_SCISSOR_TEST);
  glScissor(x, y, w, h);
  glViewport(x, y, w, h);
  glClearColor(kBackground[0], kBackground[1], kBackground[2], 1.0f);
  glDepthMask(GL_TRUE);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);

  // Opaque geometry first, with depth; the meshes' winding is not consistent, so no culling.
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_CULL_FACE);
  glDisable(GL_BLEND);
  glUseProgram(s.program);
  s.view_projection = camera.projection(static_cast<double>(w) / h) * camera.view();
  for (const Impl::Solid& box : s.boxes) s.drawMesh(s.cube, box.model, box.colour);
  s.drawArm(view.arm_joints, view.busy ? kBusyArmColour : opaque(kArmColour));
  if (view.show_target) s.drawSphere(view.target, 0.015f, kTargetColour);
  if (view.show_contact) {
    s.drawSphere(view.contact_point, 0.012f, kContactColour);
    s.drawArrow(view.contact_point, view.force_N, view.arrow_m_per_N);
  }

  // The ghost last, blended over the opaque scene; no depth writes, so that its overlapping
  // parts do not hide one another.
  if (view.show_real) {
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glDepthMask(GL_FALSE);
    s.drawArm(view.real_joints, kGhostColour);
  }

  saved.restore();
}

Vec3 OrbitCamera::eye() const noexcept {
  // Yaw 0 puts the eye at -y of the focus (front view); positive yaw turns it anticlockwise
  // about z (seen from above), positive pitch lifts it.
  const double c = std::cos(pitch_rad);
  return focus +
         distance_m * Vec3(c * std::sin(yaw_rad), -c * std::cos(yaw_rad), std::sin(pitch_rad));
}

Vec3 OrbitCamera::right() const noexcept {
  return Vec3(std::cos(yaw_rad), std::sin(yaw_rad), 0.0);
}

Vec3 OrbitCamera::up() const noexcept {
  // right x forward, with forward = (focus - eye) / distance.
  const double sp = std::sin(pitch_rad);
  return Vec3(-sp * std::sin(yaw_rad), sp * std::cos(yaw_rad), std::cos(pitch_rad));
}

Eigen::Matrix4f OrbitCamera::view() const noexcept {
  // Rows: the camera's right, up and backward axes (it looks down its -z); then the eye's offset.
  Eigen::Matrix3d R;
  R.row(0) = right();
  R.row(1) = up();
  R.row(2) = right().cross(up());
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = R;
  m.topRightCorner<3, 1>() = -R * eye();
  return m.cast<float>();
}

Eigen::Matrix4f OrbitCamera::projection(double aspect) const noexcept {
  const double f = 1.0 / std::tan(0.5 * fov_y_rad);
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m(0, 0) = f / aspect;
  m(1, 1) = f;
  m(2, 2) = (kFarM + kNearM) / (kNearM - kFarM);
  m(2, 3) = 2.0 * kFarM * kNearM / (kNearM - kFarM);
  m(3, 2) = -1.0;
  return m.cast<float>();
}

}  // namespace tele::gui
