// The embedded default's devices: simulated arm, force-torque sensor and scripted operator,
// built from a profile. The executables use these; an integrator replaces them with drivers.
//
//   tele::SimSlaveDevices dev(profile);     // arm, FTS and camera in the standard work cell
//   tele::SlaveEngine slave(profile, dev.mirrored, dev.fts, &dev.camera);
#pragma once

#include <memory>

#include "tele/arm/work_cell.hpp"
#include "tele/config/profile.hpp"
#include "tele/drivers/arm_mirror.hpp"
#include "tele/sim/mujoco_arm.hpp"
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

// The arm of arm.model ("sim": kinematic; "mujoco": physics) in `cell`. Throws ConfigError.
std::unique_ptr<RobotArm> makeSimArm(const Profile& p, const WorkCell& cell);
// The sensor on that arm: MuJoCo's at the flange for the MuJoCo arm, else the contact law's.
std::unique_ptr<ForceTorqueSensor> makeSimFts(const Profile& p, RobotArm& arm,
                                              const WorkCell& cell);

// The engine drives `mirrored` (the arm, published for other threads); the camera renders the
// arm from the mirror's view on its own thread.
struct SimSlaveDevices {
  explicit SimSlaveDevices(const Profile& p)
      : cell(slaveCell(p)),
        block_height_m(p.world.block_height_m),
        block_appears_ns(sToNs(p.world.block_appears_s)),
        arm_owned(makeSimArm(p, cell)),
        arm(*arm_owned),
        mirrored(arm),
        fts_owned(makeSimFts(p, arm, cell)),
        fts(*fts_owned),
        camera(mirrored.view(), cell, simCameraParams(p)) {}
  // The MuJoCo arm, or null for the kinematic one.
  [[nodiscard]] MujocoArm* physics() const noexcept {
    return dynamic_cast<MujocoArm*>(arm_owned.get());
  }
  // world.block_height_m: at `t_ns` since the session began (the caller's count: the lockstep
  // loop's), once past world.block_appears_s, the block is placed on the table under the tool.
  // The cell is read by the arm, the sensor and the camera: call it where they run.
  void stepWorld(int64_t t_ns) noexcept;

  // The standard cell, with world.block_height_m's block out of reach until it appears.
  static WorkCell slaveCell(const Profile& p);

  WorkCell cell;
  const double block_height_m;
  const int64_t block_appears_ns;
  bool block_placed = false;
  std::unique_ptr<RobotArm> arm_owned;
  RobotArm& arm;
  MirroredArm mirrored;
  std::unique_ptr<ForceTorqueSensor> fts_owned;
  ForceTorqueSensor& fts;
  SimCamera camera;
};

struct SimMasterDevices {
  explicit SimMasterDevices(const Profile& p)
      : cell(WorkCell::standard()), op(scriptedOperatorParams(p), cell) {}
  WorkCell cell;
  ScriptedOperator op;
};

}  // namespace tele
