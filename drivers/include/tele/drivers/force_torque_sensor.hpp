// Force-torque sensor interface: a 6-axis wrench in the sensor frame, stamped when sensed.
//
// The slave engine calls sample() at the sensor rate on its control loop and sends each reading
// at once. The reading's orientation in the base frame comes from the arm, not the sensor.
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"
#include "tele/drivers/device_status.hpp"

namespace tele {

struct FtReading {
  Wrench w_sensor;        // force (N) and torque (N·m) in the sensor frame
  int64_t sensed_ns = 0;  // when the sample was taken (this process's monotonic clock)
  bool contact = false;   // the simulation knows; hardware reports false
  DeviceStatus status = DeviceStatus::kOk;  // not ok: no reading (the wrench is not to be used)
};

class ForceTorqueSensor {
 public:
  virtual ~ForceTorqueSensor() = default;

  virtual void open() {}
  virtual void close() {}
  // Sampling rate (Hz) the sensor is configured for.
  [[nodiscard]] virtual double rateHz() const noexcept = 0;
  // Takes one sample now. Real-time safe.
  virtual FtReading sample(int64_t now_ns) noexcept = 0;
};

}  // namespace tele
