// A simulated operator holding the stylus, behind the HapticDevice interface.
//
// Moves the stylus through a pick-and-place task, time-scripted and deterministic from a seed:
// approach above the pick point, descend to touch the table, press into it, lift, carry over to
// the place point (on top of the box), descend and place, lift and return; then repeat. Segments
// are minimum-jerk with a small seeded tremor. The script is planned in the robot base frame and
// mapped back through the same scale as the master's TeleopMapping, so the hand goes where the
// script intends. Forces written to the device are kept, as a hand would feel them.
//
// An operator who watches the display (wait_for_arm, and a view given to watch()) does not leave
// a work waypoint (start, touch, press, place, back home) before the arm shown on the master's
// display has arrived there: at the end of its dwell the script holds, the stylus staying at the
// waypoint (tremor continuing), until the view shows the displayed hand within
// arrive_tolerance_m of it and not busy. At a via point on the way (above the pick point, near the
// surface, above the box) it waits only while the display shows the system busy.
//
// With a hand (params.hand), the script is the operator's intent: the stylus is a body the grip's
// impedance pulls towards the scripted position, and the force written to the device acts on it
// (hand_stylus.hpp), integrated up to each read(); pressing, the hand also pushes into the surface
// with push_force_N. Without one the stylus is exactly the scripted position (a position source:
// the force is kept, as felt, but moves nothing).
//
// The task is the paper's pick and place (above) or, for the bilateral experiment, a press: from
// home over to above the pick point (free motion), down to touch the table, a press of
// press_dwell_s, lift and back home.
//
// Script time is the time the script has run: seconds since the first read() minus the time held
// so far (waitedS()). It equals real time since the first read for an operator who does not wait.
// The waypoint times, scriptedHandPose() and phaseAt() are in script time; the tremor runs on
// real time, since the hand keeps shaking while it waits.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <optional>

#include "tele/arm/work_cell.hpp"
#include "tele/drivers/haptic_device.hpp"
#include "tele/drivers/operator_view.hpp"
#include "tele/sim/bilateral_record.hpp"
#include "tele/sim/hand_stylus.hpp"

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
  // Hold at each waypoint's departure until the watched view shows the arm there (watch()).
  bool wait_for_arm = false;
  double arrive_tolerance_m = 0.003;  // displayed hand to waypoint (base frame), for arrival
  OperatorTask task = OperatorTask::kPickAndPlace;
  std::optional<HandParams> hand;  // none: the stylus is the scripted position
  StylusParams stylus;
  double push_force_N = 0.5;   // intended push into the surface while pressing (device frame)
  double push_swing = 0.0;     // a dynamic press: the push swings by this fraction about it
  double push_hz = 1.0;        // at this frequency, from the press waypoint on
  double press_dwell_s = 4.0;  // the press task's press
};

class ScriptedOperator final : public HapticDevice {
 public:
  enum class Phase : uint8_t { kApproach, kTouch, kPress, kLift, kCarry, kPlace, kRetreat, kDone };

  ScriptedOperator(const ScriptedOperatorParams& params, const WorkCell& cell);

  // Watches `view` (null: stop watching); it must outlive the operator. Call before the first
  // read(), from any thread before the haptic loop starts. Without wait_for_arm it is ignored.
  void watch(const OperatorView* view) noexcept { view_ = view; }

  // The stylus at now_ns (the script starts at the first read). Called by one thread, the haptic
  // loop, with non-decreasing now_ns. Real-time safe.
  HapticSample read(int64_t now_ns) noexcept override;
  DeviceStatus writeForce(const Vec3& f_device_N, int64_t now_ns) noexcept override;
  [[nodiscard]] double maxForceN() const noexcept override { return params_.max_force_N; }

  // Where the script is at script time `t_s` (base frame hand target, tremor included as at real
  // time t_s: exactly home + position_scale * read().p while the operator has not waited).
  // Real-time safe.
  [[nodiscard]] Pose scriptedHandPose(double t_s) const noexcept;
  // The task phase at script time `t_s`. Real-time safe.
  [[nodiscard]] Phase phaseAt(double t_s) const noexcept;
  [[nodiscard]] double cycleDurationS() const noexcept;
  [[nodiscard]] static const char* phaseName(Phase p) noexcept;
  // Logs the master port (the hand and stylus) at every read() into `log` (null: stop); with a
  // hand only. Before the haptic loop starts; `log` must outlive the operator's use.
  void record(PortLog<MasterPortSample>* log) noexcept { log_ = log; }
  // The hand and stylus, as of the latest read(): the haptic loop's thread only.
  [[nodiscard]] const HandStylus* handStylus() const noexcept {
    return params_.hand ? &hand_ : nullptr;
  }
  // Last force written to the device (N, device frame) and the largest magnitude so far.
  [[nodiscard]] Vec3 lastForce() const noexcept;
  [[nodiscard]] double peakForceN() const noexcept { return peak_force_.load(); }

  // Script time (s) at now_ns, as of the latest read() (0 before it); phaseAt(scriptTimeS(now))
  // is the phase the operator is in. Callable from any thread. Real-time safe.
  [[nodiscard]] double scriptTimeS(int64_t now_ns) const noexcept;
  // Total time (s) held at departures so far, as of the latest read(). Callable from any thread.
  // Real-time safe.
  [[nodiscard]] double waitedS() const noexcept;
  // A non-repeating script has finished at now_ns: past its last departure, back at home.
  // Callable from any thread. Real-time safe.
  [[nodiscard]] bool done(int64_t now_ns) const noexcept;

 private:
  struct Waypoint {
    Vec3 p_base;
    double t_s;        // arrival time from cycle start
    double t_leave_s;  // departure time (after the dwell), >= t_s
    Phase phase;       // the phase that ends at this waypoint (segment to it, and its dwell)
    bool work;         // the task needs the arm here; else a via point
  };
  static constexpr int kMaxWaypoints = 10;

  // Seconds into the current cycle; negative once a non-repeating script is done.
  [[nodiscard]] double cycleTime(double t_s) const noexcept;
  // Seeded stylus tremor (device frame, m) at `t_s` after the first read.
  [[nodiscard]] Vec3 tremor(double t_s) const noexcept;
  // The hand target at script time t_script_s with the tremor of real time t_real_s (seconds
  // since the first read). Real-time safe.
  [[nodiscard]] Pose handPose(double t_script_s, double t_real_s) const noexcept;
  // Script time (s) of departure number n (n = cycle * kWaypoints + waypoint). Real-time safe.
  [[nodiscard]] double departureS(int64_t n) const noexcept;
  // The view shows the arm arrived at departure n's waypoint, and not busy. Real-time safe.
  [[nodiscard]] bool arrivedAt(int64_t n) const noexcept;
  // Holds at departures only with wait_for_arm and a view.
  [[nodiscard]] bool waits() const noexcept { return params_.wait_for_arm && view_ != nullptr; }

  // The intended push force at script time t_s (device frame): ramped in over the press phase.
  [[nodiscard]] Vec3 pushForce(double t_s) const noexcept;

  ScriptedOperatorParams params_;
  std::array<Waypoint, kMaxWaypoints> waypoints_{};
  int waypoint_count_ = 0;
  HandStylus hand_;
  int64_t last_read_ns_ = -1;  // the hand is integrated up to here
  Vec3 p_intent_prev_ = Vec3::Zero();
  std::array<double, 6> tremor_phase_{};
  const OperatorView* view_ = nullptr;
  PortLog<MasterPortSample>* log_ = nullptr;
  // Written by read() only; atomic so that other threads may ask scriptTimeS(), waitedS() and
  // done(). Real time of the first read, total time held, the script time (ns) of the hold in
  // progress (-1: not holding) and how many departures have been passed (when waiting).
  std::atomic<int64_t> t_start_ns_{-1};
  std::atomic<int64_t> waited_ns_{0};
  std::atomic<int64_t> hold_script_ns_{-1};
  std::atomic<int64_t> departures_passed_{0};
  std::array<std::atomic<double>, 3> last_force_{};
  std::atomic<double> peak_force_{0.0};
};

}  // namespace tele
