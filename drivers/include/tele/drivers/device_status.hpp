// What a device's real-time call reports, as ros2_control's read()/write() return a status: ok,
// or a fault and its reason. The engines act on a fault (the slave holds the arm, the master
// fades the force and sends no command) and count and log it; they never throw for one.
//
//   HapticSample s = device.read(now);           // s.status
//   FtReading r = sensor.sample(now);             // r.status
//   DeviceStatus st = arm.update(now);
//   if (st != DeviceStatus::kOk) log(deviceStatusName(st));
#pragma once

#include <cstdint>

namespace tele {

enum class DeviceStatus : uint8_t {
  kOk,
  kDisconnected,  // the device is gone (unplugged, its link closed)
  kTimeout,       // no fresh data from the device in time (a silent sensor)
  kBadData,       // what the device sent is malformed or out of range
  kHardware,      // the device reports a fault of its own (an amplifier, a status word)
};
constexpr size_t kDeviceStatusCount = 5;

// "ok", "disconnected", "timeout", "bad_data", "hardware". Real-time safe.
constexpr const char* deviceStatusName(DeviceStatus s) noexcept {
  switch (s) {
    case DeviceStatus::kOk: return "ok";
    case DeviceStatus::kDisconnected: return "disconnected";
    case DeviceStatus::kTimeout: return "timeout";
    case DeviceStatus::kBadData: return "bad_data";
    case DeviceStatus::kHardware: return "hardware";
  }
  return "?";
}

}  // namespace tele
