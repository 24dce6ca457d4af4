#include "tele/sim/sim_setup.hpp"

namespace tele {

SimArmParams simArmParams(const Profile& p) {
  SimArmParams a;
  a.motion_a_s_per_mm = p.arm.motion_a_s_per_mm;
  a.motion_b_s = p.arm.motion_b_s;
  a.motion_noise_s = p.arm.motion_noise_s;
  a.seed = p.arm.seed;
  return a;
}

SimFtsParams simFtsParams(const Profile& p) {
  SimFtsParams f;
  f.rate_hz = p.fts.rate_hz;
  f.contact = contactLaw(p);
  f.noise_N = p.fts.noise_N;
  f.noise_Nm = p.fts.noise_Nm;
  f.bias_N = Vec3(p.fts.bias_N[0], p.fts.bias_N[1], p.fts.bias_N[2]);
  f.bias_Nm = Vec3(p.fts.bias_Nm[0], p.fts.bias_Nm[1], p.fts.bias_Nm[2]);
  f.seed = p.fts.seed;
  return f;
}

std::unique_ptr<RobotArm> makeSimArm(const Profile& p, const WorkCell& cell) {
  if (p.arm.model != "mujoco") return std::make_unique<SimArm>(simArmParams(p));
  MujocoArmParams m;
  m.model_file = p.arm.model_file;
  m.planner = simArmParams(p);
  m.mode = p.slave.mode;
  m.contact = contactLaw(p);
  m.servo_stiffness_N_per_m = p.arm.servo_stiffness_N_per_m;
  m.servo_damping_ratio = p.arm.servo_damping_ratio;
  m.servo_reference_mass_kg = p.arm.servo_reference_mass_kg;
  return std::make_unique<MujocoArm>(m, cell);
}

std::unique_ptr<ForceTorqueSensor> makeSimFts(const Profile& p, RobotArm& arm,
                                              const WorkCell& cell) {
  const SimFtsParams f = simFtsParams(p);
  if (const auto* physics = dynamic_cast<const MujocoArm*>(&arm)) {
    return std::make_unique<MujocoFts>(*physics, f);
  }
  return std::make_unique<SimFts>(arm, cell, f);
}

SimCameraParams simCameraParams(const Profile& p) {
  SimCameraParams c;
  c.format = CameraFormat{p.video.width, p.video.height, p.video.fps};
  c.geometry = simArmParams(p).geometry;
  return c;
}

ScriptedOperatorParams scriptedOperatorParams(const Profile& p) {
  ScriptedOperatorParams o;
  o.seed = p.op.seed;
  o.position_scale = p.master.position_scale;
  o.X_base_hand_home =
      ArmKinematics(simArmParams(p).geometry).forward(simArmParams(p).geometry.q_home);
  o.press_depth_m = p.op.press_depth_m;
  o.time_scale = p.op.time_scale;
  o.tremor_m = p.op.tremor_m;
  o.max_force_N = p.master.max_force_N;
  o.repeat = p.op.repeat;
  o.wait_for_arm = p.op.wait_for_arm;
  o.arrive_tolerance_m = p.op.arrive_tolerance_mm * 1e-3;
  o.task = p.op.task;
  HandParams hand = gripPreset(p.op.grip);
  if (p.op.hand_mass_kg > 0.0) hand.mass_kg = p.op.hand_mass_kg;
  if (p.op.hand_damping_Ns_per_m > 0.0) hand.damping_Ns_per_m = p.op.hand_damping_Ns_per_m;
  if (p.op.hand_stiffness_N_per_m > 0.0) hand.stiffness_N_per_m = p.op.hand_stiffness_N_per_m;
  o.hand = hand;
  o.stylus.peak_force_N = p.master.max_force_N;
  o.stylus.mass_kg = p.op.stylus_mass_kg;
  o.stylus.friction_N = p.op.stylus_friction_N;
  o.push_force_N = p.op.push_force_N;
  o.push_swing = p.op.push_swing;
  o.push_hz = p.op.push_hz;
  return o;
}

namespace {
// Where world.block_height_m's block waits until it appears: far out of the arm's reach.
const Vec3 kBlockAway(0.0, 0.0, -100.0);
constexpr double kBlockHalfSideM = 0.05;
constexpr double kBlockClearanceM = 0.03;  // the tool's centre at least this far above its top
}  // namespace

WorkCell SimSlaveDevices::slaveCell(const Profile& p) {
  WorkCell c = WorkCell::standard();
  if (p.world.block_height_m > 0.0) {
    c.boxes.push_back(Box{"block", kBlockAway,
                          Vec3(kBlockHalfSideM, kBlockHalfSideM, 0.5 * p.world.block_height_m)});
  }
  return c;
}

// Real-time safe: moves a box the cell already has.
void SimSlaveDevices::stepWorld(int64_t t_ns) noexcept {
  if (block_height_m <= 0.0 || block_placed || t_ns < block_appears_ns) return;
  // On the table top (z = 0) under the tool, once the tool is clear above where its top will be.
  const Vec3 tool = arm.state().X_base_hand.p;
  if (tool.z() < block_height_m + kBlockClearanceM) return;
  block_placed = true;
  cell.boxes.back().center_base = Vec3(tool.x(), tool.y(), 0.5 * block_height_m);
}

}  // namespace tele
