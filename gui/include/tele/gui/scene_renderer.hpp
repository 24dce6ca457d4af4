// The operator window's 3D view: the VR arm, the work cell, the hand target, the real arm's
// last reported pose as a ghost, and the contact point with the measured force vector, drawn
// with OpenGL 3.3 core (through libepoxy) into a viewport of the current framebuffer.
//
// Frames (all in the robot base frame: z up, origin on the table top at the foot of joint 1):
// the arm is drawn from its joint positions (ArmKinematics::jointPositions), the cell's boxes
// from WorkCell, both with the simulated arm's dimensions.
//
//   // with a current OpenGL 3.3 core context:
//   tele::gui::SceneRenderer scene(tele::ArmGeometry{}, tele::WorkCell::standard());
//   tele::gui::SceneView view;
//   view.arm_joints = kin.jointPositions(q);
//   scene.draw(view, tele::gui::OrbitCamera{}, x, y, w, h);
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>

#include "tele/arm/kinematics.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/types.hpp"

namespace tele::gui {

// What one frame of the 3D view shows (base frame, metres and newtons).
struct SceneView {
  // The displayed (VR) arm: base, shoulder, elbow, wrist centre, flange, tool point.
  std::array<Vec3, 6> arm_joints{};
  // The real arm as last reported by the slave, drawn as a translucent ghost.
  bool show_real = false;
  std::array<Vec3, 6> real_joints{};
  // The commanded hand target, a small marker.
  bool show_target = false;
  Vec3 target = Vec3::Zero();
  // The measured contact force, an arrow of length force_N * arrow_m_per_N from `contact_point`
  // along the force, with a marker at the point, both drawn over the scene (pressing down, the
  // force points up the tool, which would hide it). No arrow below 0.05 N.
  bool show_contact = false;
  Vec3 contact_point = Vec3::Zero();
  Vec3 force_N = Vec3::Zero();
  double arrow_m_per_N = 0.02;
  // Blocking mode's busy state: the VR arm is tinted while the system is busy.
  bool busy = false;
  // control.architecture = "local_model": the surface the force is rendered from, a translucent
  // square through `model_point` (on the surface) across `model_normal`, more opaque as the
  // estimate's confidence (0..1) grows.
  bool show_model = false;
  Vec3 model_point = Vec3::Zero();
  Vec3 model_normal = Vec3::UnitZ();
  double model_confidence = 0.0;
};

// A camera orbiting a focus point: yaw about the base z axis (0: looking along +y, from the
// front of the cell), pitch above the horizon, distance from the focus.
struct OrbitCamera {
  double yaw_rad = -0.6;
  double pitch_rad = 0.45;
  double distance_m = 1.6;
  Vec3 focus = Vec3(0.35, 0.0, 0.15);
  double fov_y_rad = 0.8;

  [[nodiscard]] Vec3 eye() const noexcept;
  // The camera's right and up axes in the base frame (unit vectors), for mapping screen drags.
  [[nodiscard]] Vec3 right() const noexcept;
  [[nodiscard]] Vec3 up() const noexcept;
  // Column-major matrices for OpenGL: world -> eye, and eye -> clip for `aspect` (w / h).
  [[nodiscard]] Eigen::Matrix4f view() const noexcept;
  [[nodiscard]] Eigen::Matrix4f projection(double aspect) const noexcept;
};

class SceneRenderer {
 public:
  // Compiles the shaders and builds the meshes. Needs a current OpenGL 3.3 core context, which
  // must stay current on this thread for every call and for the destructor. Throws tele::Error
  // when a shader fails to compile or link (with the GL info log).
  SceneRenderer(const ArmGeometry& geometry, const WorkCell& cell);
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  // Draws `view` seen by `camera` into the viewport (x, y, w, h) of the bound framebuffer (GL
  // coordinates: origin lower left), clearing that rectangle only. Leaves the GL state as it
  // found it for the blend, depth test, face culling (mode and front face), scissor test,
  // viewport, bound program, VAO and array buffer (Dear ImGui's renderer runs after it).
  // Allocates nothing after construction.
  void draw(const SceneView& view, const OrbitCamera& camera, int x, int y, int w, int h);

  // The colours it draws with (linear 0..1 RGB), for tests that look for them in the pixels.
  static constexpr std::array<float, 3> kArmColour{0.92f, 0.55f, 0.16f};
  static constexpr std::array<float, 3> kForceColour{0.90f, 0.15f, 0.15f};
  static constexpr std::array<float, 3> kBackground{0.11f, 0.125f, 0.16f};

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tele::gui
