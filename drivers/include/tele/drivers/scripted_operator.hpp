// A simulated operator holding the stylus, behind the HapticDevice interface.
//
// Moves the stylus through a pick-and-place task, time-scripted and deterministic from a seed:
// approach above the pick point, descend to touch the table, press into it, lift, carry over to
// the place point (on top of the box), descend and place, lift and return; then repeat. Segments
// are minimum-jerk with a small seeded tremor. The script is planned in the robot base frame and
// mapped back through the same scale as the master's TeleopMapping, so the hand goes where the
// script intends. Forces written to the device are kept, as a hand would feel them.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>

#include "tele/drivers/haptic_device.hpp"
#include "tele/drivers/work_cell.hpp"

namespace tele {

struct ScriptedOperatorParams {
  uint64_t seed = 1;
  double position_scale = 1.0;   // hand m per stylus m, as in the teleop mapping
  Pose X_base_hand_home;         // where the mapping anchors the stylus's start pose
  double press_depth_m = 0.004;  // how far below the surface the operator pushes (robot frame)
  double time_scale = 1.0;       // >1 slows the whole task down
  double tremor_m = 0.0002;      // stylus tremor amplitude
  double max_force_N = 3.3;
  bool repeat = true;
};

class ScriptedOperator final : public HapticDevice {
 public:
  enum class Phase : uint8_t { kApproach, kTouch, kPress, kLift, kCarry, kPlace, kRetreat, kDone };

  ScriptedOperator(const ScriptedOperatorParams& params, const WorkCell& cell);

  HapticSample read(int64_t now_ns) noexcept override;
  void writeForce(const Vec3& f_device_N, int64_t now_ns) noexcept override;
  [[nodiscard]] double maxForceN() const noexcept override { return params_.max_force_N; }

  // Where the script is at `t_s` seconds after its first read (base frame hand target, tremor
  // included: exactly home + position_scale * read().p). Real-time safe.
  [[nodiscard]] Pose scriptedHandPose(double t_s) const noexcept;
  [[nodiscard]] Phase phaseAt(double t_s) const noexcept;
  [[nodiscard]] double cycleDurationS() const noexcept;
  [[nodiscard]] static const char* phaseName(Phase p) noexcept;
  // Last force written to the device (N, device frame) and the largest magnitude so far.
  [[nodiscard]] Vec3 lastForce() const noexcept;
  [[nodiscard]] double peakForceN() const noexcept { return peak_force_.load(); }

 private:
  struct Waypoint {
    Vec3 p_base;
    double t_s;        // arrival time from cycle start
    double t_leave_s;  // departure time (after the dwell), >= t_s
    Phase phase;       // the phase that ends at this waypoint (segment to it, and its dwell)
  };
  static constexpr int kWaypoints = 10;

  // Seconds into the current cycle; negative once a non-repeating script is done.
  [[nodiscard]] double cycleTime(double t_s) const noexcept;
  // Seeded stylus tremor (device frame, m) at `t_s` after the first read.
  [[nodiscard]] Vec3 tremor(double t_s) const noexcept;

  ScriptedOperatorParams params_;
  std::array<Waypoint, kWaypoints> waypoints_{};
  std::array<double, 6> tremor_phase_{};
  int64_t t_start_ns_ = -1;
  std::array<std::atomic<double>, 3> last_force_{};
  std::atomic<double> peak_force_{0.0};
};

}  // namespace tele
