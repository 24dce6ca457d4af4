// The work cell the simulated arm works in: axis-aligned boxes (the table, a box on it) in the
// robot base frame, and sphere-against-box contact queries for the force simulation and, later,
// for local force rendering on the master.
#pragma once

#include <string>
#include <vector>

#include "tele/core/types.hpp"

namespace tele {

struct Box {
  std::string name;
  Vec3 center_base = Vec3::Zero();
  Vec3 half_extents_m = Vec3::Zero();
};

struct WorkCell {
  std::vector<Box> boxes;

  // The standard cell: a table whose top is the base plane z = 0, and a 10x10x6 cm box on it.
  static WorkCell standard();
};

struct Contact {
  double penetration_m = 0.0;        // > 0 when the sphere is inside a box
  Vec3 normal_base = Vec3::UnitZ();  // outward surface normal at the contact
  Vec3 point_base = Vec3::Zero();    // closest surface point
  int box = -1;                      // index into WorkCell::boxes
};

// Deepest contact of a sphere (centre, radius) with the cell; false when there is none.
// Real-time safe.
[[nodiscard]] bool sphereContact(const WorkCell& cell, const Vec3& center_base, double radius_m,
                                 Contact& out) noexcept;

}  // namespace tele
