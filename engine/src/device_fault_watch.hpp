// The faults one real-time device call reports (HapticDevice::read, RobotArm::update, ...):
// every faulted call counted, each run of them counted and logged once, with its reason, and the
// recovery logged. The engine decides what a fault does (hold the arm, fade the force).
//
//   DeviceFaultWatch arm_faults("arm update", "arm held", rtlog);
//   if (!arm_faults.check(arm.update(now))) ...   // control thread, every tick
//
// One thread calls check(); any thread reads the counts. Real-time safe, but for the
// constructor and json().
#pragma once

#include <array>
#include <atomic>
#include <nlohmann/json.hpp>
#include <string>

#include "side_common.hpp"
#include "tele/drivers/device_status.hpp"
#include "tele/threads/rt_log.hpp"

namespace tele::detail {

class DeviceFaultWatch {
 public:
  // `call` names the device call in the log ("haptic device read"); `consequence` says what the
  // engine does about it ("force faded out, no commands").
  DeviceFaultWatch(const std::string& call, const std::string& consequence, RtLog& log)
      : log_(log), recovered_(call + ": ok again") {
    for (size_t i = 1; i < kDeviceStatusCount; ++i) {
      // RtLog keeps the format pointer: each message is made once, here. Braces are fmt's.
      messages_[i] =
          call + " fault (" + deviceStatusName(static_cast<DeviceStatus>(i)) + "): " + consequence;
    }
  }

  // True when `s` is ok. A fault is counted; the first of a run is logged.
  bool check(DeviceStatus s) noexcept {
    if (s == DeviceStatus::kOk) {
      if (faulted_) log_.info(recovered_.c_str());
      faulted_ = false;
      return true;
    }
    bump(faults_);
    last_.store(static_cast<uint8_t>(s), std::memory_order_relaxed);
    if (!faulted_) {
      bump(runs_);
      // A status outside the enum (a driver that lies) is logged as a hardware fault.
      const auto i = static_cast<size_t>(s);
      log_.warn(messages_[i < kDeviceStatusCount ? i : static_cast<size_t>(DeviceStatus::kHardware)]
                    .c_str());
    }
    faulted_ = true;
    return false;
  }
  // The call's latest result was a fault (the calling thread's view).
  [[nodiscard]] bool faulted() const noexcept { return faulted_; }
  [[nodiscard]] uint64_t faults() const noexcept { return faults_.load(); }

  // {"faults": calls that failed, "runs": runs of them, "last": the latest fault's reason}.
  [[nodiscard]] nlohmann::json json() const {
    return {{"faults", faults_.load()},
            {"runs", runs_.load()},
            {"last", deviceStatusName(static_cast<DeviceStatus>(last_.load()))}};
  }

 private:
  RtLog& log_;
  std::string recovered_;
  std::array<std::string, kDeviceStatusCount> messages_;
  bool faulted_ = false;
  std::atomic<uint64_t> faults_{0};
  std::atomic<uint64_t> runs_{0};
  std::atomic<uint8_t> last_{0};  // DeviceStatus
};

}  // namespace tele::detail
