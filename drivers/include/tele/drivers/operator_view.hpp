// What an operator sees on the master's display, for a simulated operator that watches it.
//
// The master implements this over what it renders (the VR arm, and in blocking mode the "busy"
// indicator); a ScriptedOperator with wait_for_arm looks at it before leaving each waypoint, as a
// real operator does not move on before the arm shown on the display has arrived.
//
//   tele::ScriptedOperator op(params, cell);
//   op.watch(&master_display);  // before the first read()
#pragma once

#include "tele/core/types.hpp"

namespace tele {

class OperatorView {
 public:
  virtual ~OperatorView() = default;
  // The displayed VR arm's hand position (base frame) and whether the display shows the system
  // busy (blocking mode: a command is in progress). False while nothing is displayed yet.
  // Real-time safe: the haptic thread calls it every tick.
  virtual bool look(Vec3& p_hand_base, bool& busy) const noexcept = 0;
};

}  // namespace tele
