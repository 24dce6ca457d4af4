// motion_model.toml: the arm's fitted motion-time model Fro(L) = a·L + b, as tele-calibrate writes
// it and a profile points to it (`sync.model_file = "PATH"`).
//
//   tele::MotionModelFile m{fit, 2.0, 60.0, "sim", "default"};
//   std::ofstream("out/motion_model.toml") << tele::motionModelToml(m);
//   tele::MotionModel model = tele::readMotionModelFile("out/motion_model.toml").fit.model;
//
// The file holds one [motion_model] table; every key is required and no other key is accepted,
// so a typo is caught rather than silently replaced by a default. Set-up only, not real-time.
#pragma once

#include <string>

#include "tele/core/motion_model.hpp"

namespace tele {

struct MotionModelFile {
  LinearFit fit;                      // model, standard errors, r2, residual, n
  double L_min_mm = 0, L_max_mm = 0;  // range of the calibration's distances
  std::string arm;                    // arm.model it was measured on, e.g. "sim"
  std::string profile;                // profile name the calibration ran with
};

// Text of a motion_model.toml: a comment header saying what it is and how a profile points to it
// (`sync.model_file = "PATH"`), then a [motion_model] table with keys a_s_per_mm, b_s,
// a_se_s_per_mm, b_se_s, r2, residual_s, samples, L_min_mm, L_max_mm, arm, profile. Numbers are
// written so that they read back exactly.
std::string motionModelToml(const MotionModelFile& m);

// Reads one; throws tele::ConfigError naming the file and key on a missing or unparsable file, a
// missing, unknown or mistyped key, a non-finite or out-of-range value (a must be > 0 and
// < 1 s/mm, b >= 0 and < 10 s, the errors, residual and L range >= 0 with L_min <= L_max,
// 0 <= r2 <= 1, samples >= 3).
MotionModelFile readMotionModelFile(const std::string& path);

}  // namespace tele
