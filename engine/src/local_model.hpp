// The master's local model of the surface the tool touches (control.architecture =
// "local_model", docs/local-model.md): force rendered at the haptic rate from the contact between
// the hand's command (the VR tool's centre, base frame, slave units) and a plane with a contact
// law, so that the force the operator feels has no round trip in it.
//
//   - The prior is the VR work cell's table top (its nominal geometry, the tool tip's radius
//     above it) with control.model_prior_stiffness_N_per_m; nothing of the slave's world is read.
//   - The slave's estimates (net::ModelUpdateMsg) are the target; the rendered model moves to each
//     with the time constant control.model_blend_s (plane point, normal, stiffness, damping), so
//     that a new or moved surface, or a softer one, comes in without a step. The force's rate
//     limit and the passivity controller on the hand's port (MasterPassivity, budget: the energy
//     the hand put into the model) bound what the blend could still inject.
//   - An estimate out of the profile's bounds is refused and counted: the master renders the
//     measured force (direct feedback under passivity control) until a good one arrives.
//
//   LocalModel model(profile);
//   model.offer(msg, arrival_ns);            // the slave's newest estimate (haptic thread)
//   const Vec3 f = model.force(p_cmd, now);  // every haptic tick: the force on the tool
//
// Threads: one owner (the haptic thread); json() and shown() from any thread. Real-time safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "tele/config/profile.hpp"
#include "tele/core/types.hpp"
#include "tele/net/wire.hpp"
#include "tele/threads/mailbox.hpp"

namespace tele::detail {

// The surface as rendered, for the display (the VR scene draws the plane, its confidence).
struct ShownSurface {
  Vec3 normal = Vec3::UnitZ();
  Vec3 point = Vec3::Zero();
  double stiffness_N_per_m = 0.0;
  double confidence = 0.0;  // the slave's, of the estimate the rendering moves to (0: the prior)
  bool fallback = false;    // rendering the measured force instead
};

class LocalModel {
 public:
  explicit LocalModel(const Profile& p) noexcept;

  // The slave's estimate: an older one than held is dropped (kStale), one out of the profile's
  // stiffness bounds is refused (kRefused) and starts the fallback; a good one ends it.
  enum class Offer : uint8_t { kAccepted, kStale, kRefused };
  Offer offer(const net::ModelUpdateMsg& m, int64_t now) noexcept;
  // The force of the environment on the tool at `p_cmd` (base frame, N, slave units), the
  // blend advanced one tick. Zero when not `anchored` (and the tool's rate taken afresh).
  Vec3 force(const Vec3& p_cmd, bool anchored, int64_t now) noexcept;
  // Whether an estimate was refused and no good one has come since: render the measured force.
  [[nodiscard]] bool fallback() const noexcept { return fallback_; }
  // Any thread.
  [[nodiscard]] ShownSurface shown() const noexcept;
  [[nodiscard]] nlohmann::json json() const;

 private:
  struct Law {
    Vec3 n = Vec3::UnitZ();
    Vec3 q = Vec3::Zero();  // a point of the plane the tool's centre meets
    double k = 0.0;
    double b = 0.0;
  };
  void converging(int64_t now) noexcept;
  [[nodiscard]] Law blended(double a) const noexcept;
  [[nodiscard]] static double depthOf(const Law& l, const Vec3& p) noexcept {
    return l.n.dot(l.q - p);
  }

  const double k_min_, k_max_;
  const double alpha_;  // the blend's coefficient per tick
  const double dt_s_;
  const double rate_alpha_;        // the depth rate's filter coefficient per tick
  const double max_blend_step_N_;  // the most the blend may change the force in one tick
  Law rendered_, target_;
  double confidence_ = 0.0;
  bool fallback_ = false;
  net::EstimateOrder order_;
  bool have_rate_ = false;
  double depth_prev_ = 0.0;
  double depth_rate_ = 0.0;
  // Convergence: from the first estimate in contact (and each one whose plane moved more than
  // kMovedM), until the rendered stiffness and plane are last outside kConvergedTolerance of it.
  int64_t event_ns_ = 0;
  bool touched_ = false;  // an estimate in contact has arrived
  Vec3 event_q_ = Vec3::Zero();
  bool in_event_ = false;
  Mailbox<ShownSurface> shown_;
  std::atomic<uint64_t> accepted_{0}, stale_{0}, refused_{0}, fallback_ticks_{0}, contact_ticks_{0};
  std::atomic<double> first_convergence_ms_{-1.0};
  std::atomic<double> last_convergence_ms_{-1.0};
  std::atomic<uint32_t> events_{0};
  std::atomic<double> depth_max_mm_{0.0};
  std::atomic<uint64_t> rate_limited_ticks_{0};
};

}  // namespace tele::detail
