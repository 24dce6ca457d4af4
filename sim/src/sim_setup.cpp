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
  f.stiffness_N_per_m = p.fts.stiffness_N_per_m;
  f.damping_Ns_per_m = p.fts.damping_Ns_per_m;
  f.friction = p.fts.friction;
  f.tip_radius_m = p.fts.tip_radius_m;
  f.noise_N = p.fts.noise_N;
  f.noise_Nm = p.fts.noise_Nm;
  f.bias_N = Vec3(p.fts.bias_N[0], p.fts.bias_N[1], p.fts.bias_N[2]);
  f.bias_Nm = Vec3(p.fts.bias_Nm[0], p.fts.bias_Nm[1], p.fts.bias_Nm[2]);
  f.seed = p.fts.seed;
  return f;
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
  return o;
}

}  // namespace tele
