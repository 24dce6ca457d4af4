#include "tele/gui/scene_renderer.hpp"

#include <epoxy/gl.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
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
// The local model's surface: 12 cm square, 1 mm thick, alpha from 0.2 (the prior) to 0.6.
constexpr Rgba kModelColour{0.85f, 0.35f, 0.75f, 0.2f};
constexpr float kModelHalfSideM = 0.06f;

Rgba opaque(const std::array<float, 3>& c) {
  return {c[0], c[1], c[2], 1.0f};
}

// Positions and normals arrive in the base frame, placed on the CPU, so that the scene is four
// draw calls at most (boxes, solid parts, ghost, contact) sharing one uniform.
const char* const kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec4 a_colour;
uniform mat4 u_view_projection;
out vec3 v_normal;
out vec4 v_colour;
void main() {
  v_normal = a_normal;
  v_colour = a_colour;
  gl_Position = u_view_projection * vec4(a_position, 1.0);
}
)";

// Lambert + ambient with a fixed light from above, in front and to the left of the cell.
const char* const kFragmentShader = R"(#version 330 core
in vec3 v_normal;
in vec4 v_colour;
out vec4 frag_colour;
const vec3 kLight = normalize(vec3(-0.3, -0.5, 0.8));
void main() {
  float lambert = max(dot(normalize(v_normal), kLight), 0.0);
  frag_colour = vec4(v_colour.rgb * (0.35 + 0.65 * lambert), v_colour.a);
}
)";

// A shader's or a program's info log, through its pair of GL query functions.
template <typename GetIv, typename GetLog>
std::string infoLog(GLuint object, GetIv get_iv, GetLog get_log) {
  GLint length = 0;
  get_iv(object, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(std::max(length, 1)), '\0');
  get_log(object, length, nullptr, log.data());
  return log.c_str();
}

GLuint compileShader(GLenum type, const char* source) {
  const GLuint shader = glCreateShader(type);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok == GL_TRUE) return shader;
  const std::string log = infoLog(shader, glGetShaderiv, glGetShaderInfoLog);
  glDeleteShader(shader);
  throw Error(std::string("scene renderer: ") + (type == GL_VERTEX_SHADER ? "vertex" : "fragment") +
              " shader failed to compile: " + log);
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
  const std::string log = infoLog(program, glGetProgramiv, glGetProgramInfoLog);
  glDeleteProgram(program);
  throw Error("scene renderer: shader program failed to link: " + log);
}

// A unit mesh in its own frame: a triangle soup of points with their normals, each triangle
// counterclockwise seen from outside (GL's front face), so that opaque back faces can be culled.
struct Point {
  Vec3f position, normal;
};
using Mesh = std::vector<Point>;

void addQuad(Mesh& m, const std::array<Vec3f, 4>& p, const std::array<Vec3f, 4>& n) {
  for (const int i : {0, 1, 2, 0, 2, 3}) m.push_back({p[i], n[i]});
}

// The cube [-1, 1]^3, so that a box's placement scales by its half extents.
Mesh cubeMesh() {
  Mesh m;
  for (int axis = 0; axis < 3; ++axis) {
    for (const float sign : {-1.0f, 1.0f}) {
      const Vec3f n = sign * Vec3f::Unit(axis);
      const Vec3f a = Vec3f::Unit((axis + 1) % 3);
      // a x b points out of the face, as the quad goes counterclockwise about a x b.
      const Vec3f b = sign * Vec3f::Unit((axis + 2) % 3);
      addQuad(m, {n - a - b, n + a - b, n + a + b, n - a + b}, {n, n, n, n});
    }
  }
  return m;
}

// Radius 1, from z = 0 to z = 1 (a cylinder) or to an apex at z = 1 (a cone), with its caps.
Mesh roundMesh(bool cone) {
  constexpr int kSegments = 24;
  Mesh m;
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
      m.insert(m.end(), {{r0, n0}, {r1, n1}, {top_centre, (n0 + n1).normalized()}});
    } else {
      addQuad(m, {r0, r1, r1 + top_centre, r0 + top_centre}, {r0, r1, r1, r0});
      m.insert(m.end(), {{top_centre, Vec3f::UnitZ()},
                         {r0 + top_centre, Vec3f::UnitZ()},
                         {r1 + top_centre, Vec3f::UnitZ()}});
    }
    m.insert(m.end(), {{Vec3f::Zero(), down}, {r1, down}, {r0, down}});
  }
  return m;
}

// A low-poly unit sphere (latitude/longitude bands).
Mesh sphereMesh() {
  constexpr int kStacks = 8;
  constexpr int kSlices = 12;
  const auto point = [](int stack, int slice) {
    const float theta = kTwoPi * 0.5f * static_cast<float>(stack) / kStacks;
    const float phi = kTwoPi * static_cast<float>(slice) / kSlices;
    return Vec3f(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
  };
  Mesh m;
  for (int i = 0; i < kStacks; ++i) {
    for (int j = 0; j < kSlices; ++j) {
      const std::array<Vec3f, 4> p{point(i, j), point(i + 1, j), point(i + 1, j + 1),
                                   point(i, j + 1)};
      addQuad(m, p, p);
    }
  }
  return m;
}

// Where a unit mesh goes in the base frame: p_base = linear * p + offset.
struct Placement {
  Eigen::Matrix3f linear;
  Vec3f offset;
};

Placement scaledAt(const Vec3& centre, const Vec3f& scale) {
  return {scale.asDiagonal(), centre.cast<float>()};
}

// Maps the unit cylinder/cone (z from 0 to 1) onto `length` along unit `dir` from `from`.
Placement along(const Vec3f& from, const Vec3f& dir, float length, float radius) {
  return {Eigen::Quaternionf::FromTwoVectors(Vec3f::UnitZ(), dir) *
              Vec3f(radius, radius, length).asDiagonal(),
          from};
}

// One vertex as the shader reads it: position and normal in the base frame, colour with alpha.
struct Vertex {
  std::array<float, 3> position, normal;
  Rgba colour;
};

// The GL state draw() changes, saved on entry and put back on exit.
struct SavedState {
  GLboolean blend, depth_test, cull_face, scissor_test, depth_mask;
  GLint program, vao, array_buffer, depth_func, cull_face_mode, front_face, blend_src_rgb,
      blend_dst_rgb, blend_src_alpha, blend_dst_alpha;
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
    glGetIntegerv(GL_ARRAY_BUFFER_BINDING, &array_buffer);
    glGetIntegerv(GL_DEPTH_FUNC, &depth_func);
    glGetIntegerv(GL_CULL_FACE_MODE, &cull_face_mode);
    glGetIntegerv(GL_FRONT_FACE, &front_face);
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
    glBindBuffer(GL_ARRAY_BUFFER, static_cast<GLuint>(array_buffer));
    glDepthFunc(static_cast<GLenum>(depth_func));
    glCullFace(static_cast<GLenum>(cull_face_mode));
    glFrontFace(static_cast<GLenum>(front_face));
    glBlendFuncSeparate(static_cast<GLenum>(blend_src_rgb), static_cast<GLenum>(blend_dst_rgb),
                        static_cast<GLenum>(blend_src_alpha), static_cast<GLenum>(blend_dst_alpha));
    glViewport(viewport[0], viewport[1], viewport[2], viewport[3]);
    glScissor(scissor[0], scissor[1], scissor[2], scissor[3]);
    glClearColor(clear_colour[0], clear_colour[1], clear_colour[2], clear_colour[3]);
  }
};

}  // namespace

struct SceneRenderer::Impl {
  GLuint program = 0;
  GLint u_view_projection = -1;
  GLuint vao = 0;
  GLuint vbo = 0;
  Mesh cylinder = roundMesh(false);
  Mesh cone = roundMesh(true);
  Mesh sphere = sphereMesh();
  Mesh cube;
  std::array<float, 5> link_radius_m{};
  // The vertex buffer's contents, kept on the CPU: the cell's boxes (uploaded once), then each
  // frame's opaque parts and its ghost. Sized in the constructor for the most a frame can hold.
  std::vector<Vertex> vertices;
  size_t box_count = 0;
  size_t count = 0;

  // Appends `mesh` placed by `at` in `colour`.
  void add(const Mesh& mesh, const Placement& at, const Rgba& colour) {
    // Normals go through the inverse transpose, as the cylinders scale non-uniformly.
    const Eigen::Matrix3f normal = at.linear.inverse().transpose();
    for (const Point& p : mesh) {
      Vertex& v = vertices[count++];
      Eigen::Map<Vec3f>(v.position.data()) = at.linear * p.position + at.offset;
      Eigen::Map<Vec3f>(v.normal.data()) = normal * p.normal;
      v.colour = colour;
    }
  }

  void addSphere(const Vec3& centre, float radius, const Rgba& colour) {
    add(sphere, scaledAt(centre, Vec3f::Constant(radius)), colour);
  }

  // Links as cylinders between consecutive points, a sphere at each joint and at the tool point.
  void addArm(const std::array<Vec3, 6>& joints, const Rgba& colour) {
    for (size_t i = 0; i + 1 < joints.size(); ++i) {
      const Vec3f from = joints[i].cast<float>();
      const Vec3f d = joints[i + 1].cast<float>() - from;
      const float length = d.norm();
      if (length > 1e-6f) add(cylinder, along(from, d / length, length, link_radius_m[i]), colour);
      addSphere(joints[i + 1], 1.15f * link_radius_m[i], colour);
    }
  }

  // Shaft and cone head from `point` along `force_N`, |force_N| * m_per_N long.
  void addArrow(const Vec3& point, const Vec3& force_N, double m_per_N) {
    const double magnitude = force_N.norm();
    const auto length = static_cast<float>(magnitude * m_per_N);
    if (magnitude < 0.05 || length <= 1e-6f) return;
    const Vec3f from = point.cast<float>();
    const Vec3f dir = (force_N / magnitude).cast<float>();
    const float head = std::min(0.3f * length, 0.03f);
    const Rgba colour = opaque(kForceColour);
    add(cylinder, along(from, dir, length - head, 0.007f), colour);
    add(cone, along(from + (length - head) * dir, dir, head, 0.016f), colour);
  }
};

SceneRenderer::SceneRenderer(const ArmGeometry& geometry, const WorkCell& cell)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.program = linkProgram();
  s.u_view_projection = glGetUniformLocation(s.program, "u_view_projection");
  const auto reach = static_cast<float>(geometry.upper_arm_m + geometry.forearm_m);
  for (size_t i = 0; i < kLinkRadiusM.size(); ++i) {
    s.link_radius_m[i] = kLinkRadiusM[i] * reach / kDefaultReachM;
  }

  // Room for the boxes and for the most a frame adds: the arm, the target, the contact marker,
  // the arrow's shaft and head, the ghost arm and the model's surface.
  const Mesh cube = cubeMesh();
  s.cube = cube;
  const size_t arm = s.link_radius_m.size() * (s.cylinder.size() + s.sphere.size());
  s.vertices.resize(cell.boxes.size() * cube.size() + 2 * arm + 2 * s.sphere.size() +
                    s.cylinder.size() + s.cone.size() + cube.size());
  // The cell does not move: its boxes are placed once, at the front of the buffer.
  for (const Box& box : cell.boxes) {
    s.add(cube, scaledAt(box.center_base, box.half_extents_m.cast<float>()),
          box.name == "table" ? kTableColour : kBoxColour);
  }
  s.box_count = s.count;

  // One buffer at its full size, the frames rewrite the part after the boxes; leave no VAO or
  // buffer bound behind.
  GLint vao = 0;
  GLint array_buffer = 0;
  glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &vao);
  glGetIntegerv(GL_ARRAY_BUFFER_BINDING, &array_buffer);
  glGenVertexArrays(1, &s.vao);
  glGenBuffers(1, &s.vbo);
  glBindVertexArray(s.vao);
  glBindBuffer(GL_ARRAY_BUFFER, s.vbo);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(s.vertices.size() * sizeof(Vertex)),
               s.vertices.data(), GL_DYNAMIC_DRAW);
  const auto attribute = [](GLuint index, GLint size, size_t offset) {
    glEnableVertexAttribArray(index);
    glVertexAttribPointer(index, size, GL_FLOAT, GL_FALSE, sizeof(Vertex),
                          reinterpret_cast<const void*>(offset));
  };
  attribute(0, 3, offsetof(Vertex, position));
  attribute(1, 3, offsetof(Vertex, normal));
  attribute(2, 4, offsetof(Vertex, colour));
  glBindVertexArray(static_cast<GLuint>(vao));
  glBindBuffer(GL_ARRAY_BUFFER, static_cast<GLuint>(array_buffer));
}

SceneRenderer::~SceneRenderer() {
  glDeleteVertexArrays(1, &impl_->vao);
  glDeleteBuffers(1, &impl_->vbo);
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

  // This frame's vertices after the boxes, into the preallocated array and then uploaded in one
  // piece: the opaque parts, the ghost, then the contact marker and force arrow.
  s.count = s.box_count;
  s.addArm(view.arm_joints, view.busy ? kBusyArmColour : opaque(kArmColour));
  if (view.show_target) s.addSphere(view.target, 0.015f, kTargetColour);
  const size_t opaque_count = s.count;
  if (view.show_real) s.addArm(view.real_joints, kGhostColour);
  if (view.show_model) {
    Rgba c = kModelColour;
    c[3] += 0.4f * static_cast<float>(std::clamp(view.model_confidence, 0.0, 1.0));
    const Eigen::Quaternionf R =
        Eigen::Quaternionf::FromTwoVectors(Vec3f::UnitZ(), view.model_normal.cast<float>());
    s.add(s.cube,
          {R * Vec3f(kModelHalfSideM, kModelHalfSideM, 0.0005f).asDiagonal(),
           view.model_point.cast<float>()},
          c);
  }
  const size_t ghost_end = s.count;
  if (view.show_contact) {
    s.addSphere(view.contact_point, 0.012f, kContactColour);
    s.addArrow(view.contact_point, view.force_N, view.arrow_m_per_N);
  }
  glBindVertexArray(s.vao);
  glBindBuffer(GL_ARRAY_BUFFER, s.vbo);
  glBufferSubData(GL_ARRAY_BUFFER, static_cast<GLintptr>(s.box_count * sizeof(Vertex)),
                  static_cast<GLsizeiptr>((s.count - s.box_count) * sizeof(Vertex)),
                  s.vertices.data() + s.box_count);

  // Opaque geometry first, with depth and without back faces, which it hides anyway. The boxes
  // get a call of their own: the table reaches out of the view, and llvmpipe takes a whole call
  // down its slower clipping path when any of its triangles needs clipping (measured: twice the
  // CPU time with the arm in the same call).
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glEnable(GL_CULL_FACE);
  glCullFace(GL_BACK);
  glFrontFace(GL_CCW);
  glDisable(GL_BLEND);
  glUseProgram(s.program);
  const Mat4 view_projection = camera.projection(static_cast<double>(w) / h) * camera.view();
  glUniformMatrix4fv(s.u_view_projection, 1, GL_FALSE, view_projection.data());
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(s.box_count));
  glDrawArrays(GL_TRIANGLES, static_cast<GLint>(s.box_count),
               static_cast<GLsizei>(opaque_count - s.box_count));

  // The ghost last, blended over the opaque scene, back faces included; no depth writes, so that
  // its overlapping parts do not hide one another.
  if (ghost_end > opaque_count) {
    glDisable(GL_CULL_FACE);
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glDepthMask(GL_FALSE);
    glDrawArrays(GL_TRIANGLES, static_cast<GLint>(opaque_count),
                 static_cast<GLsizei>(ghost_end - opaque_count));
  }

  // The contact and its force over everything: pressing down, the force points up the tool and
  // would be hidden inside it.
  if (s.count > ghost_end) {
    glEnable(GL_CULL_FACE);
    glDisable(GL_BLEND);
    glDisable(GL_DEPTH_TEST);
    glDrawArrays(GL_TRIANGLES, static_cast<GLint>(ghost_end),
                 static_cast<GLsizei>(s.count - ghost_end));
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
