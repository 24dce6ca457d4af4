// The embedded default's devices: simulated arm, force-torque sensor and scripted operator,
// built from a profile. The executables use these; an integrator replaces them with drivers.
//
//   tele::SimSlaveDevices dev(profile);     // arm + FTS in the standard work cell
//   tele::SlaveEngine slave(profile, dev.arm, dev.fts);
#pragma once

#include "tele/config/profile.hpp"
#include "tele/drivers/scripted_operator.hpp"
#include "tele/drivers/sim_arm.hpp"
#include "tele/drivers/sim_fts.hpp"
#include "tele/drivers/work_cell.hpp"

namespace tele {

SimArmParams simArmParams(const Profile& p);
SimFtsParams simFtsParams(const Profile& p);
// The operator plans in the base frame around the simulated arm's home pose.
ScriptedOperatorParams scriptedOperatorParams(const Profile& p);

struct SimSlaveDevices {
  explicit SimSlaveDevices(const Profile& p)
      : cell(WorkCell::standard()), arm(simArmParams(p)), fts(arm, cell, simFtsParams(p)) {}
  WorkCell cell;
  SimArm arm;
  SimFts fts;
};

struct SimMasterDevices {
  explicit SimMasterDevices(const Profile& p)
      : cell(WorkCell::standard()), op(scriptedOperatorParams(p), cell) {}
  WorkCell cell;
  ScriptedOperator op;
};

}  // namespace tele
