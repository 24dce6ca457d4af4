// The operator's camera commands as text, for a terminal or a script driving tele-master
// (`--camera-stdin`) and for integrators: one line becomes one CameraControlMsg.
//
//   zoom N            N steps in (N > 0) or out (N < 0)
//   fov DEG           horizontal field of view, degrees
//   pan N | tilt N    N steps (pan > 0: left, tilt > 0: up)
//   look PAN TILT     absolute pan and tilt from the home direction, degrees
//   home              look 0 0
//   follow on|off     keep the hand in view
//
//   tele::net::CameraControlMsg c;
//   if (std::string err = tele::parseCameraCommand("zoom +2", c); err.empty())
//     master.sendCameraControl(c);
#pragma once

#include <string>
#include <string_view>

#include "tele/net/wire.hpp"

namespace tele {

// Fills `out` (control_id left 0) and returns "", or returns what is wrong with the line. Values
// are checked against the wire protocol's limits. Not real-time.
std::string parseCameraCommand(std::string_view line, net::CameraControlMsg& out);

}  // namespace tele
