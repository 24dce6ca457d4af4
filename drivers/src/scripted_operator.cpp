#include "tele/drivers/scripted_operator.hpp"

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
    : params_(params) {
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

  // The task: position, nominal segment duration to reach it, dwell there, phase.
  struct Step {
    Vec3 p;
    double move_s, dwell_s;
    Phase phase;
  };
  const std::array<Step, kWaypoints> steps = {{
      {home, 0.0, 0.5, Phase::kApproach},
      {at(pick, hover_pick_z), 4.5, 1.0, Phase::kApproach},
      {at(pick, touch_z + kNearSurface_m), 1.5, 0.3, Phase::kTouch},
      {at(pick, touch_z), 2.0, 0.8, Phase::kTouch},
      {at(pick, touch_z - params_.press_depth_m), 1.5, 1.5, Phase::kPress},
      {at(pick, hover_pick_z), 1.5, 0.5, Phase::kLift},
      {at(place, hover_place_z), 3.5, 0.8, Phase::kCarry},
      {at(place, box_top.z() + kTipRadius_m - kPlacePress_m), 2.0, 1.5, Phase::kPlace},
      {at(place, hover_place_z), 1.5, 0.2, Phase::kRetreat},
      {home, 4.0, 0.7, Phase::kRetreat},
  }};

  // Arrival and departure times with seeded ±10 % durations, scaled by time_scale.
  double t = 0.0;
  for (int i = 0; i < kWaypoints; ++i) {
    const Step& st = steps[static_cast<size_t>(i)];
    Waypoint& w = waypoints_[static_cast<size_t>(i)];
    t += st.move_s * (1.0 + jitter(kDurationJitter)) * params_.time_scale;
    w.p_base = st.p;
    w.t_s = t;
    t += st.dwell_s * (1.0 + jitter(kDurationJitter)) * params_.time_scale;
    w.t_leave_s = t;
    w.phase = st.phase;
  }
  for (double& ph : tremor_phase_) ph = kTwoPi * 0.5 * (1.0 + unit());
}

double ScriptedOperator::cycleDurationS() const noexcept {
  return waypoints_[kWaypoints - 1].t_leave_s;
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
  for (const Waypoint& w : waypoints_) {
    if (t < w.t_leave_s) return w.phase;
  }
  return waypoints_[kWaypoints - 1].phase;
}

// Real-time safe.
Pose ScriptedOperator::scriptedHandPose(double t_s) const noexcept {
  Pose X;
  X.q = params_.X_base_hand_home.q;
  const double t = cycleTime(t_s);
  // Done: back at home, hand at rest (no tremor).
  if (t < 0.0) {
    X.p = params_.X_base_hand_home.p;
    return X;
  }
  // Find the segment or dwell containing t; minimum-jerk between consecutive waypoints.
  X.p = waypoints_[kWaypoints - 1].p_base;
  for (int i = 0; i < kWaypoints; ++i) {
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
  X.p += params_.position_scale * tremor(t_s);
  return X;
}

// Real-time safe.
HapticSample ScriptedOperator::read(int64_t now_ns) noexcept {
  if (t_start_ns_ < 0) t_start_ns_ = now_ns;
  const Pose X = scriptedHandPose(nsToS(now_ns - t_start_ns_));
  // Inverse of the teleop mapping anchored at home: p_base = home + scale * p_stylus.
  HapticSample out;
  out.X_device_stylus.p = (X.p - params_.X_base_hand_home.p) / params_.position_scale;
  out.X_device_stylus.q = Quat::Identity();
  out.buttons = 0;
  return out;
}

// Real-time safe: lock-free atomics only.
void ScriptedOperator::writeForce(const Vec3& f_device_N, int64_t /*now_ns*/) noexcept {
  for (int i = 0; i < 3; ++i) {
    last_force_[static_cast<size_t>(i)].store(f_device_N[i], std::memory_order_relaxed);
  }
  // Peak magnitude: raise it with a compare-exchange loop (other threads only read).
  const double mag = f_device_N.norm();
  double peak = peak_force_.load(std::memory_order_relaxed);
  while (mag > peak && !peak_force_.compare_exchange_weak(peak, mag, std::memory_order_relaxed)) {
  }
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
