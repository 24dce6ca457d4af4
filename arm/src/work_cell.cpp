#include "tele/arm/work_cell.hpp"

#include <cmath>

namespace tele {

WorkCell WorkCell::standard() {
  WorkCell cell;
  // Table: 1.2 x 1.2 m, 5 cm thick, its top face is the base plane z = 0; it spans x in
  // [-0.3, 0.9] so the arm's base stands on it.
  cell.boxes.push_back(Box{"table", Vec3(0.3, 0.0, -0.025), Vec3(0.6, 0.6, 0.025)});
  // Box to place on: 10 x 10 x 6 cm standing on the table, top face at z = 0.06.
  cell.boxes.push_back(Box{"box", Vec3(0.45, -0.15, 0.03), Vec3(0.05, 0.05, 0.03)});
  return cell;
}

// Real-time safe: no allocation, a pass over the boxes.
bool sphereContact(const WorkCell& cell, const Vec3& center_base, double radius_m,
                   Contact& out) noexcept {
  bool found = false;
  for (int i = 0; i < static_cast<int>(cell.boxes.size()); ++i) {
    const Box& box = cell.boxes[static_cast<size_t>(i)];
    const Vec3 lo = box.center_base - box.half_extents_m;
    const Vec3 hi = box.center_base + box.half_extents_m;
    const Vec3 closest = center_base.cwiseMax(lo).cwiseMin(hi);
    const Vec3 d = center_base - closest;
    const double dist = d.norm();
    Contact c;
    c.box = i;
    if (dist > 0.0) {
      // Centre outside the box: the closest surface point and the direction to the centre.
      c.penetration_m = radius_m - dist;
      c.normal_base = d / dist;
      c.point_base = closest;
    } else {
      // Centre inside: push out through the face it is nearest to (least penetration).
      int axis = 0;
      double sign = 1.0;
      double best = hi[0] - center_base[0];
      for (int k = 0; k < 3; ++k) {
        const double to_hi = hi[k] - center_base[k];
        const double to_lo = center_base[k] - lo[k];
        if (to_hi < best) {
          best = to_hi;
          axis = k;
          sign = 1.0;
        }
        if (to_lo < best) {
          best = to_lo;
          axis = k;
          sign = -1.0;
        }
      }
      c.penetration_m = radius_m + best;
      c.normal_base = Vec3::Zero();
      c.normal_base[axis] = sign;
      c.point_base = center_base;
      c.point_base[axis] = sign > 0.0 ? hi[axis] : lo[axis];
    }
    // Keep the deepest penetration over all boxes.
    if (c.penetration_m > 0.0 && (!found || c.penetration_m > out.penetration_m)) {
      out = c;
      found = true;
    }
  }
  return found;
}

}  // namespace tele
