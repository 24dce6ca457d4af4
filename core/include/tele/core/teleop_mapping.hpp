// Master -> slave motion mapping: stylus pose in the device frame to a hand target in the robot
// base frame, with position scaling and a clutch for re-indexing.
//
// The mapping is relative: at the first update (and whenever the clutch is released) it anchors
// the current stylus pose to the current hand target, so the arm never jumps. While the clutch is
// held the target stays where it is and the operator can re-centre the stylus.
//
//   tele::TeleopMapping map(params, home_pose);
//   tele::Pose target = map.update(stylus_pose, buttons);   // each haptic tick; real-time safe
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"

namespace tele {

struct TeleopParams {
  double position_scale = 1.0;            // m of hand motion per m of stylus motion
  Quat R_base_device = Quat::Identity();  // device frame expressed in the robot base frame
  bool map_orientation = true;            // false: the hand keeps its anchored orientation
};

class TeleopMapping {
 public:
  TeleopMapping(const TeleopParams& params, const Pose& X_base_hand_home);

  // Hand target for this stylus pose and these buttons. Real-time safe.
  Pose update(const Pose& X_device_stylus, uint32_t buttons) noexcept;

  // Takes `X_base_hand` (the hand's actual pose) as the target and re-anchors the stylus to it at
  // the next update, e.g. when the slave reports its pose after (re)connecting. Real-time safe.
  void reanchor(const Pose& X_base_hand) noexcept;

  [[nodiscard]] const Pose& target() const noexcept { return target_; }
  [[nodiscard]] bool clutched() const noexcept { return clutched_; }
  // Number of re-indexing events (clutch releases plus the first anchor).
  [[nodiscard]] uint64_t reindexCount() const noexcept { return reindex_count_; }

 private:
  void anchor(const Pose& X_device_stylus) noexcept;

  TeleopParams params_;
  Pose target_;
  Pose anchor_stylus_;  // stylus pose at the last anchor, device frame
  Pose anchor_hand_;    // hand target at the last anchor, base frame
  bool anchored_ = false;
  bool clutched_ = false;
  uint64_t reindex_count_ = 0;
};

}  // namespace tele
