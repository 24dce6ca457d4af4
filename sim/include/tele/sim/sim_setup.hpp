// The embedded default's devices: simulated arm, force-torque sensor and scripted operator,
// built from a profile. The executables use these; an integrator replaces them with drivers.
//
//   tele::SimSlaveDevices dev(profile);     // arm, FTS and camera in the standard work cell
//   tele::SlaveEngine slave(profile, dev.mirrored, dev.fts, &dev.camera);
#pragma once

#include "tele/arm/work_cell.hpp"
#include "tele/config/profile.hpp"
#include "tele/drivers/arm_mirror.hpp"
#include "tele/sim/scripted_operator.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/sim/sim_fts.hpp"

namespace tele {

SimArmParams simArmParams(const Profile& p);
SimFtsParams simFtsParams(const Profile& p);
// The camera at video.width x video.height and video.fps.
SimCameraParams simCameraParams(const Profile& p);
// The operator plans in the base frame around the simulated arm's home pose.
ScriptedOperatorParams scriptedOperatorParams(const Profile& p);

// The engine drives `mirrored` (the arm, published for other threads); the camera renders the
// arm from the mirror's view on its own thread.
struct SimSlaveDevices {
  explicit SimSlaveDevices(const Profile& p)
      : cell(WorkCell::standard()),
        arm(simArmParams(p)),
        mirrored(arm),
        fts(arm, cell, simFtsParams(p)),
        camera(mirrored.view(), cell, simCameraParams(p)) {}
  WorkCell cell;
  SimArm arm;
  MirroredArm mirrored;
  SimFts fts;
  SimCamera camera;
};

struct SimMasterDevices {
  explicit SimMasterDevices(const Profile& p)
      : cell(WorkCell::standard()), op(scriptedOperatorParams(p), cell) {}
  WorkCell cell;
  ScriptedOperator op;
};

}  // namespace tele
