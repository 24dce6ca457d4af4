#include "tele/sim/scripted_operator.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "tele/core/clock.hpp"

namespace tele {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// The tool tip radius the script assumes (SimFtsParams::tip_radius_m default).
constexpr double kTipRadius_m = 0.01;
// Task geometry, base frame: pick point on the table, hover heights, placing press.
constexpr double kPickX_m = 0.40, kPickY_m = 0.12;
constexpr double kHoverPick_z_m = 0.10;      // above the pick point
constexpr double kNearSurface_m = 0.02;      // fast approach stops this far above the touch
constexpr double kHoverPlaceAbove_m = 0.08;  // above the box top
constexpr double kPlacePress_m = 0.002;      // how far the tip goes into the box top
// Seeded variation: waypoint positions (m, uniform ±) and durations (relative, uniform ±).
constexpr double kPositionJitter_m = 0.003;
constexpr double kDurationJitter = 0.10;
// Tremor: per axis a slow drift and a physiological tremor component, faded in over kTremorFade.
constexpr double kTremorHz[2] = {1.3, 9.1};
constexpr double kTremorWeight[2] = {0.4, 0.6};
constexpr double kTremorFade_s = 0.5;

// The cell's box named `name`, or null.
const Box* findBox(const WorkCell& cell, const char* name) {
  for (const Box& b : cell.boxes) {
    if (b.name == name) return &b;
  }
  return nullptr;
}

double minimumJerk(double s) noexcept {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}

}  // namespace

ScriptedOperator::ScriptedOperator(const ScriptedOperatorParams& params, const WorkCell& cell)
    : params_(params), hand_(params.hand.value_or(HandParams{}), params.stylus) {
  // Uniform in [-1, 1) straight from the engine's bits (mt19937_64 output is fully specified,
  // unlike the standard distributions), so a seed gives the same script with any toolchain.
  std::mt19937_64 rng(params_.seed);
  const auto unit = [&rng]() {
    return static_cast<double>(rng() >> 11) * (2.0 / 9007199254740992.0) - 1.0;
  };
  const auto jitter = [&unit](double amplitude) { return amplitude * unit(); };

  // Surfaces from the cell: the table top, and the top and centre of the box to place on.
  const Box* table = findBox(cell, "table");
  const Box* box = findBox(cell, "box");
  const double table_z = table ? table->center_base.z() + table->half_extents_m.z() : 0.0;
  const Vec3 box_top = box ? Vec3(box->center_base.x(), box->center_base.y(),
                                  box->center_base.z() + box->half_extents_m.z())
                           : Vec3(0.45, -0.15, 0.06);

  // Seeded offsets: one per location (vertical moves stay vertical), hover heights too. One draw
  // per statement: the evaluation order of constructor arguments is unspecified.
  Vec3 pick(kPickX_m, kPickY_m, 0.0), place(box_top.x(), box_top.y(), 0.0);
  pick.x() += jitter(kPositionJitter_m);
  pick.y() += jitter(kPositionJitter_m);
  place.x() += jitter(kPositionJitter_m);
  place.y() += jitter(kPositionJitter_m);
  const double hover_pick_z = table_z + kHoverPick_z_m + jitter(kPositionJitter_m);
  const double hover_place_z = box_top.z() + kHoverPlaceAbove_m + jitter(kPositionJitter_m);
  const double touch_z = table_z + kTipRadius_m;
  const Vec3 home = params_.X_base_hand_home.p;
  const auto at = [](const Vec3& xy, double z) { return Vec3(xy.x(), xy.y(), z); };

  // The task: position, nominal segment duration to reach it, dwell there, phase, and whether the
  // work needs the arm at it (start, touch, press, place, back home) or it is a via point on the
  // way, which a watching operator passes without waiting for the arm.
  struct Step {
    Vec3 p;
    double move_s, dwell_s;
    Phase phase;
    bool work;
  };
  const std::array<Step, kMaxWaypoints> pick_and_place = {{
      {home, 0.0, 0.5, Phase::kApproach, true},
      {at(pick, hover_pick_z), 4.5, 1.0, Phase::kApproach, false},
      {at(pick, touch_z + kNearSurface_m), 1.5, 0.3, Phase::kTouch, false},
      {at(pick, touch_z), 2.0, 0.8, Phase::kTouch, true},
      {at(pick, touch_z - params_.press_depth_m), 1.5, 1.5, Phase::kPress, true},
      {at(pick, hover_pick_z), 1.5, 0.5, Phase::kLift, false},
      {at(place, hover_place_z), 3.5, 0.8, Phase::kCarry, false},
      {at(place, box_top.z() + kTipRadius_m - kPlacePress_m), 2.0, 1.5, Phase::kPlace, true},
      {at(place, hover_place_z), 1.5, 0.2, Phase::kRetreat, false},
      {home, 4.0, 0.7, Phase::kRetreat, true},
  }};
  // The bilateral experiment's press: free motion over, approach, press, release, back.
  const std::array<Step, kMaxWaypoints> press = {{
      {home, 0.0, 0.5, Phase::kApproach, true},
      {at(pick, hover_pick_z), 2.0, 0.3, Phase::kApproach, false},
      {at(pick, touch_z + kNearSurface_m), 1.0, 0.3, Phase::kTouch, false},
      {at(pick, touch_z), 1.5, 0.5, Phase::kTouch, true},
      {at(pick, touch_z - params_.press_depth_m), 0.5, params_.press_dwell_s, Phase::kPress, true},
      {at(pick, hover_pick_z), 1.0, 0.3, Phase::kLift, false},
      {home, 2.0, 0.5, Phase::kRetreat, true},
  }};
  const bool is_press = params_.task == OperatorTask::kPress;
  const std::array<Step, kMaxWaypoints>& steps = is_press ? press : pick_and_place;
  waypoint_count_ = is_press ? 7 : kMaxWaypoints;

  // Arrival and departure times with seeded ±10 % durations, scaled by time_scale.
  double t = 0.0;
  for (int i = 0; i < waypoint_count_; ++i) {
    const Step& st = steps[static_cast<size_t>(i)];
    Waypoint& w = waypoints_[static_cast<size_t>(i)];
    t += st.move_s * (1.0 + jitter(kDurationJitter)) * params_.time_scale;
    w.p_base = st.p;
    w.t_s = t;
    t += st.dwell_s * (1.0 + jitter(kDurationJitter)) * params_.time_scale;
    w.t_leave_s = t;
    w.phase = st.phase;
    w.work = st.work;
  }
  for (double& ph : tremor_phase_) ph = kTwoPi * 0.5 * (1.0 + unit());
}

double ScriptedOperator::cycleDurationS() const noexcept {
  return waypoints_[static_cast<size_t>(waypoint_count_ - 1)].t_leave_s;
}

double ScriptedOperator::cycleTime(double t_s) const noexcept {
  const double cycle = cycleDurationS();
  if (t_s < 0.0) t_s = 0.0;
  if (params_.repeat) return std::fmod(t_s, cycle);
  return t_s < cycle ? t_s : -1.0;
}

Vec3 ScriptedOperator::tremor(double t_s) const noexcept {
  // Sum of sinusoids with seeded phases, faded in so the first read is exactly the origin.
  const double fade = minimumJerk(t_s / kTremorFade_s);
  Vec3 d = Vec3::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    for (int k = 0; k < 2; ++k) {
      const double phase = tremor_phase_[static_cast<size_t>(3 * k + axis)];
      d[axis] += kTremorWeight[k] * std::sin(kTwoPi * kTremorHz[k] * t_s + phase);
    }
  }
  return (fade * params_.tremor_m) * d;
}

ScriptedOperator::Phase ScriptedOperator::phaseAt(double t_s) const noexcept {
  const double t = cycleTime(t_s);
  if (t < 0.0) return Phase::kDone;
  // The first waypoint not yet left: its segment and its dwell are its phase.
  for (int i = 0; i < waypoint_count_; ++i) {
    const Waypoint& w = waypoints_[static_cast<size_t>(i)];
    if (t < w.t_leave_s) return w.phase;
  }
  return waypoints_[static_cast<size_t>(waypoint_count_ - 1)].phase;
}

// Real-time safe.
Pose ScriptedOperator::scriptedHandPose(double t_s) const noexcept {
  return handPose(t_s, t_s);
}

// Real-time safe.
Pose ScriptedOperator::handPose(double t_script_s, double t_real_s) const noexcept {
  Pose X;
  X.q = params_.X_base_hand_home.q;
  const double t = cycleTime(t_script_s);
  // Done: back at home, hand at rest (no tremor).
  if (t < 0.0) {
    X.p = params_.X_base_hand_home.p;
    return X;
  }
  // Find the segment or dwell containing t; minimum-jerk between consecutive waypoints.
  X.p = waypoints_[static_cast<size_t>(waypoint_count_ - 1)].p_base;
  for (int i = 0; i < waypoint_count_; ++i) {
    const Waypoint& w = waypoints_[static_cast<size_t>(i)];
    if (t < w.t_s && i > 0) {
      const Waypoint& prev = waypoints_[static_cast<size_t>(i - 1)];
      const double s = minimumJerk((t - prev.t_leave_s) / (w.t_s - prev.t_leave_s));
      X.p = prev.p_base + s * (w.p_base - prev.p_base);
      break;
    }
    if (t < w.t_leave_s) {
      X.p = w.p_base;
      break;
    }
  }
  // The operator's tremor, through the same scale as the teleop mapping.
  X.p += params_.position_scale * tremor(t_real_s);
  return X;
}

// Real-time safe.
double ScriptedOperator::departureS(int64_t n) const noexcept {
  const double cycles = static_cast<double>(n / waypoint_count_);
  return cycles * cycleDurationS() + waypoints_[static_cast<size_t>(n % waypoint_count_)].t_leave_s;
}

// Real-time safe.
bool ScriptedOperator::arrivedAt(int64_t n) const noexcept {
  Vec3 p_hand_base;
  bool busy = true;
  if (!view_->look(p_hand_base, busy)) return false;
  const Waypoint& w = waypoints_[static_cast<size_t>(n % waypoint_count_)];
  if (busy) return false;
  return !w.work || (p_hand_base - w.p_base).norm() <= params_.arrive_tolerance_m;
}

// Real-time safe.
HapticSample ScriptedOperator::read(int64_t now_ns) noexcept {
  int64_t t_start_ns = t_start_ns_.load(std::memory_order_relaxed);
  if (t_start_ns < 0) {
    t_start_ns = now_ns;
    t_start_ns_.store(now_ns, std::memory_order_relaxed);
  }
  const int64_t real_ns = now_ns - t_start_ns;
  const double real_s = nsToS(real_ns);
  int64_t waited_ns = waited_ns_.load(std::memory_order_relaxed);
  int64_t hold_ns = hold_script_ns_.load(std::memory_order_relaxed);
  int64_t passed = departures_passed_.load(std::memory_order_relaxed);
  int64_t script_ns = real_ns - waited_ns;
  const bool waits_for_arm = waits();

  // Holding: the script clock stands still, the real time since counts as waited, until the
  // display shows the arm at the waypoint (or the operator no longer watches).
  if (hold_ns >= 0) {
    waited_ns = real_ns - hold_ns;
    script_ns = hold_ns;
    if (!waits_for_arm || arrivedAt(passed)) {
      hold_ns = -1;
      ++passed;
    }
  }
  // Running: at each departure reached, look at the display; move on if the arm is there,
  // otherwise hold at the departure (the wait starts there, so this read already counts). The
  // hold sits 1 ns before the departure, so the held script time is still in the dwell.
  while (waits_for_arm && hold_ns < 0 && (params_.repeat || passed < waypoint_count_)) {
    const double t_leave_s = departureS(passed);
    if (nsToS(script_ns) < t_leave_s) break;
    if (arrivedAt(passed)) {
      ++passed;
      continue;
    }
    hold_ns = std::min(sToNs(t_leave_s) - 1, script_ns);
    waited_ns = real_ns - hold_ns;
    script_ns = hold_ns;
  }
  waited_ns_.store(waited_ns, std::memory_order_relaxed);
  hold_script_ns_.store(hold_ns, std::memory_order_relaxed);
  departures_passed_.store(passed, std::memory_order_relaxed);

  // The hand target: at the held waypoint, or where the script is; the tremor on real time.
  Pose X;
  if (hold_ns >= 0) {
    X.p = waypoints_[static_cast<size_t>(passed % waypoint_count_)].p_base +
          params_.position_scale * tremor(real_s);
  } else {
    X = handPose(nsToS(script_ns), real_s);
  }
  // Inverse of the teleop mapping anchored at home: p_base = home + scale * p_stylus.
  const Vec3 p_intent = (X.p - params_.X_base_hand_home.p) / params_.position_scale;
  HapticSample out;
  out.X_device_stylus.p = p_intent;
  out.X_device_stylus.q = Quat::Identity();
  out.buttons = 0;
  if (!params_.hand) return out;

  // The hand: its grip pulls the stylus towards the intent, integrated over the time since the
  // last read with the force written since (the intent's velocity from the same interval).
  if (last_read_ns_ < 0) {
    hand_.reset(p_intent);
  } else if (now_ns > last_read_ns_) {
    const double dt_s = nsToS(now_ns - last_read_ns_);
    const Vec3 v_intent = (p_intent - p_intent_prev_) / dt_s;
    // Holding at a waypoint the script time stands in its dwell: a press keeps pushing.
    const Vec3 f_push = pushForce(nsToS(script_ns));
    hand_.step(p_intent, v_intent, f_push, dt_s);
  }
  last_read_ns_ = now_ns;
  p_intent_prev_ = p_intent;
  out.X_device_stylus.p = hand_.encoderPosition();
  if (log_ != nullptr) {
    const Phase phase = phaseAt(nsToS(script_ns));
    log_->push(MasterPortSample{now_ns, hand_.position(), hand_.velocity(), hand_.motorForce(),
                                hand_.forceOnHand(), phase == Phase::kPress,
                                phase == Phase::kApproach || phase == Phase::kRetreat});
  }
  return out;
}

// Real-time safe.
Vec3 ScriptedOperator::pushForce(double t_s) const noexcept {
  if (params_.push_force_N <= 0.0 || phaseAt(t_s) != Phase::kPress) return Vec3::Zero();
  // Ramped in from the start of the press segment over its length (minimum jerk), so the push
  // is a hand's, not a step.
  const double t = cycleTime(t_s);
  for (int i = 1; i < waypoint_count_; ++i) {
    const Waypoint& w = waypoints_[static_cast<size_t>(i)];
    if (w.phase != Phase::kPress) continue;
    const Waypoint& prev = waypoints_[static_cast<size_t>(i - 1)];
    const double ramp = minimumJerk((t - prev.t_leave_s) / std::max(1e-3, w.t_s - prev.t_leave_s));
    // A dynamic press swings about the push from the waypoint on (starting upwards: the push
    // first eases, so that it never rises past the ramp's end with a step in its rate).
    const double swing =
        t > w.t_s
            ? -params_.push_swing * std::sin(2.0 * std::numbers::pi * params_.push_hz * (t - w.t_s))
            : 0.0;
    return Vec3(0.0, 0.0, -params_.push_force_N * ramp * (1.0 + swing));
  }
  return Vec3::Zero();
}

// Real-time safe.
double ScriptedOperator::scriptTimeS(int64_t now_ns) const noexcept {
  const int64_t t_start_ns = t_start_ns_.load(std::memory_order_relaxed);
  if (t_start_ns < 0) return 0.0;
  const int64_t hold_ns = hold_script_ns_.load(std::memory_order_relaxed);
  if (hold_ns >= 0) return nsToS(hold_ns);
  return nsToS(now_ns - t_start_ns - waited_ns_.load(std::memory_order_relaxed));
}

// Real-time safe.
double ScriptedOperator::waitedS() const noexcept {
  return nsToS(waited_ns_.load(std::memory_order_relaxed));
}

// Real-time safe.
bool ScriptedOperator::done(int64_t now_ns) const noexcept {
  if (params_.repeat || t_start_ns_.load(std::memory_order_relaxed) < 0) return false;
  // A waiting operator is done only once it has left the last waypoint.
  if (hold_script_ns_.load(std::memory_order_relaxed) >= 0) return false;
  if (waits() && departures_passed_.load(std::memory_order_relaxed) < waypoint_count_) {
    return false;
  }
  return scriptTimeS(now_ns) >= cycleDurationS();
}

// Real-time safe: lock-free atomics only.
DeviceStatus ScriptedOperator::writeForce(const Vec3& f_device_N, int64_t /*now_ns*/) noexcept {
  hand_.setMotorForce(f_device_N);
  for (int i = 0; i < 3; ++i) {
    last_force_[static_cast<size_t>(i)].store(f_device_N[i], std::memory_order_relaxed);
  }
  // Peak magnitude: raise it with a compare-exchange loop (other threads only read).
  const double mag = f_device_N.norm();
  double peak = peak_force_.load(std::memory_order_relaxed);
  while (mag > peak && !peak_force_.compare_exchange_weak(peak, mag, std::memory_order_relaxed)) {
  }
  return DeviceStatus::kOk;
}

Vec3 ScriptedOperator::lastForce() const noexcept {
  return Vec3(last_force_[0].load(std::memory_order_relaxed),
              last_force_[1].load(std::memory_order_relaxed),
              last_force_[2].load(std::memory_order_relaxed));
}

const char* ScriptedOperator::phaseName(Phase p) noexcept {
  switch (p) {
    case Phase::kApproach: return "approach";
    case Phase::kTouch: return "touch";
    case Phase::kPress: return "press";
    case Phase::kLift: return "lift";
    case Phase::kCarry: return "carry";
    case Phase::kPlace: return "place";
    case Phase::kRetreat: return "retreat";
    case Phase::kDone: return "done";
  }
  return "unknown";
}

}  // namespace tele
