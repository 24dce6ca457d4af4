// Test fixtures for the video tests: real frames from the simulated camera and their JPEG.
#pragma once

#include <doctest/doctest.h>

#include <cstdint>
#include <vector>

#include "tele/arm/work_cell.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"

namespace tele::test {

// A frame of the simulated camera (arm at home, standard cell, sensor noise on), stamped with
// its capture time.
inline video::RgbFrame renderedFrame(int width, int height, uint64_t seed = 3) {
  static const SimArm arm{SimArmParams{}};
  static const WorkCell cell = WorkCell::standard();
  SimCameraParams p;
  p.format.width = width;
  p.format.height = height;
  p.seed = seed;
  SimCamera cam(arm, cell, p);
  video::RgbFrame f(width, height);
  const CaptureResult r = cam.capture(1'000'000, {f.data(), f.width(), f.height(), f.stride()});
  REQUIRE(r.ok);
  f.setCaptureNs(r.capture_ns);
  return f;
}

// `f` encoded by JpegEncoder, as owned bytes.
inline std::vector<uint8_t> encodeToVector(
    const video::RgbFrame& f, int quality,
    video::ChromaSubsampling s = video::ChromaSubsampling::k420) {
  video::JpegEncoder enc(
      {.max_width = f.width(), .max_height = f.height(), .quality = quality, .subsampling = s});
  const video::JpegEncodeResult r = enc.encode(f);
  REQUIRE(r.status == video::JpegStatus::kOk);
  return {r.bytes.begin(), r.bytes.end()};
}

}  // namespace tele::test
