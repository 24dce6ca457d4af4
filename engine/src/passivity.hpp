// Time-domain passivity control of the communication channel (control.architecture = "tdpa";
// docs/passivity.md has the equations and their sources). The channel is the two-port between the
// stylus and the tool: everything between the force the device renders and the force the
// environment puts on the tool (mapping, network both ways, the slave's servo, the sensor, the
// force mapping). Each side observes the energy at its own port in the slave's units (the
// master's force over master.force_scale, its motion times master.position_scale), sends it to
// the other side (net::EnergyMsg) and keeps its own output within what entered at the far port:
//
//   master  E_out_M(k) <= E_in_S(k - T_sm)    force out, motion in: the force's component along
//                                             the stylus's predicted motion is cut (a damper)
//   slave   E_out_S(k) + push(k) <= E_in_M(k - T_ms)
//                                             motion out, force in: the servo's setpoint is held
//                                             back along the contact normal, so that what the
//                                             servo's spring still holds to push into the
//                                             surface, push = K e^2 / 2 for a setpoint e beyond
//                                             the tool, fits the budget with what went out
//
// Both observers use each tick's work, force times the motion it acted over, so the PC lags the
// observer by one tick: the channel's generated energy can exceed zero by one tick's work.
//
//   MasterPassivity pc(params);
//   pc.restart(epoch, p_stylus);                 // the mapping anchored
//   pc.remote(msg.epoch, msg.in_J, msg.out_J);   // the slave's newest EnergyMsg
//   const Vec3 f_out = pc.tick(p_stylus, f);     // every haptic tick, the force about to be
//   written
//
// Threads: one owner each (the haptic thread, the slave's control thread); the counts from any
// thread. Real-time safe after construction.
#pragma once

#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "tele/core/histogram.hpp"
#include "tele/core/types.hpp"

namespace tele::detail {

// Energy through one port of the channel, in and out (J, both >= 0 and only growing).
struct PortEnergy {
  double in_J = 0.0;
  double out_J = 0.0;
  // The work the channel did on its port this tick (> 0: out of the channel).
  void add(double work_J) noexcept {
    if (work_J > 0.0) {
      out_J += work_J;
    } else {
      in_J -= work_J;
    }
  }
};

// What both sides keep of the far side's reports: the newest epoch's largest energies.
class RemoteEnergy {
 public:
  // The epoch held counts; with `adopt_newer` (the slave) another replaces it (kNewEpoch: the
  // caller restarts its own accounting) when it is another master session's (its high 16 bits,
  // drawn at random by each master, differ) or a newer anchor of the same session (its low 16
  // bits, by serial arithmetic). Energies below those held arrived late: kStale.
  enum class Result : uint8_t { kAccepted, kNewEpoch, kStale, kOtherEpoch };
  Result offer(uint32_t epoch, double in_J, double out_J, bool adopt_newer) noexcept;
  void restart(uint32_t epoch) noexcept;
  [[nodiscard]] uint32_t epoch() const noexcept { return epoch_; }
  [[nodiscard]] double inJ() const noexcept { return e_.in_J; }
  [[nodiscard]] double outJ() const noexcept { return e_.out_J; }
  [[nodiscard]] nlohmann::json countsJson() const;

 private:
  bool have_ = false;
  uint32_t epoch_ = 0;
  PortEnergy e_;
  std::atomic<uint64_t> accepted_{0};
  std::atomic<uint64_t> stale_{0};
  std::atomic<uint64_t> other_epoch_{0};
};

// A master session's first epoch: a random session id in the high 16 bits, anchor 0.
uint32_t firstEpoch() noexcept;
// The epoch of the session's next anchor.
constexpr uint32_t nextEpoch(uint32_t epoch) noexcept {
  return (epoch & 0xFFFF0000u) | ((epoch + 1u) & 0xFFFFu);
}

class MasterPassivity {
 public:
  struct Params {
    double position_scale = 1.0;  // slave m per stylus m
    double force_scale = 1.0;     // stylus N per slave N
    double dt_s = 0.001;          // the haptic period
    double velocity_hz = 30.0;    // cut-off of the stylus velocity the PC predicts with
    // The damper's bound (device frame, N*s/m; 0: none). tdpa cuts exactly the excess, however
    // strong the damper; local_model repays its updates' energy with a damper no stronger than
    // this, so that a debt is taken back over the motion that follows instead of in one tick.
    double max_damping_Ns_per_m = 0.0;
  };
  explicit MasterPassivity(const Params& params) noexcept;

  // A new epoch from the stylus at `p_stylus` (device frame): own and remote energies from zero.
  void restart(uint32_t epoch, const Vec3& p_stylus) noexcept;
  // The slave's port energies (its EnergyMsg); another epoch's, or smaller ones, are ignored.
  void remote(uint32_t epoch, double in_J, double out_J) noexcept;
  // Observes the work the force written at the previous tick did over the stylus's motion since
  // (device frame), then returns `f` (device frame, about to be written) with its component along
  // the predicted motion cut so that the predicted output fits the budget. Before restart(): `f`.
  // `p_valid` false (the device's read failed): the position is not used, the force passes, and
  // the observer starts again from the next valid position.
  Vec3 tick(const Vec3& p_stylus, const Vec3& f, bool p_valid = true) noexcept;
  // local_model: the budget is the energy the hand put into the local model (its own port's
  // input), so that the model, whatever its updates, gives back no more than it was given.
  // Otherwise (and in local_model's fallback) the slave port's input. Real-time safe.
  // The damper's bound (Params::max_damping_Ns_per_m) applies with the local budget only.
  void useLocalBudget(bool local) noexcept { local_budget_ = local; }
  [[nodiscard]] bool localBudget() const noexcept { return local_budget_; }
  // Haptic ticks since restart() without the slave's energies of this epoch (a slave that does
  // not run tdpa sends none).
  [[nodiscard]] uint64_t ticksWithoutRemote() const noexcept { return without_remote_; }

  [[nodiscard]] uint32_t epoch() const noexcept { return epoch_; }
  [[nodiscard]] const PortEnergy& port() const noexcept { return port_; }
  // Any thread.
  [[nodiscard]] nlohmann::json json() const;

 private:
  Params params_;
  double to_slave_;  // device N*m to slave J: position_scale / force_scale
  double alpha_v_;   // the velocity filter's coefficient per tick
  bool started_ = false;
  bool resync_ = false;  // the next valid position restarts the observer's motion
  bool local_budget_ = false;
  uint64_t without_remote_ = 0;
  uint32_t epoch_ = 0;
  Vec3 p_prev_ = Vec3::Zero();
  Vec3 v_ = Vec3::Zero();  // filtered stylus velocity (device frame)
  Vec3 f_prev_ = Vec3::Zero();
  PortEnergy port_;
  RemoteEnergy remote_;
  // Written by the owner, read by any thread.
  std::atomic<double> port_in_J_{0.0};
  std::atomic<double> port_out_J_{0.0};
  std::atomic<double> remote_in_J_{0.0};
  std::atomic<double> dissipated_J_{0.0};
  std::atomic<uint64_t> active_ticks_{0};
  Histogram damping_mNs_per_m_;  // the damping on each active tick (device frame, mN*s/m)
};

class SlavePassivity {
 public:
  struct Params {
    double servo_stiffness_N_per_m = 8000.0;
    double contact_force_N = 0.2;   // from this force on, a contact: its work counts, the PC acts
    double release_force_N = 0.05;  // the PC lets go of a contact once the force falls below
  };
  explicit SlavePassivity(const Params& params) noexcept;

  // The master's port energies (its EnergyMsg): a newer epoch restarts the accounting from the
  // tool at `p_tool`.
  void remote(uint32_t epoch, double in_J, double out_J, const Vec3& p_tool) noexcept;
  // Once per tick: observes the work the environment's force `f_env` (on the tool, base frame,
  // the newest sensed) did over the tool's motion since the previous tick.
  void observe(const Vec3& f_env, const Vec3& p_tool) noexcept;
  // The servo's setpoint for the command `p_cmd` this tick (after observe()): the command, or
  // held back along the contact normal. Before the first epoch: `p_cmd`.
  Vec3 setpoint(const Vec3& p_cmd, const Vec3& p_tool) noexcept;

  // Whether a master epoch has been heard (energies are sent from then on), and which.
  [[nodiscard]] bool started() const noexcept { return started_; }
  [[nodiscard]] uint32_t epoch() const noexcept { return remote_.epoch(); }
  [[nodiscard]] const PortEnergy& port() const noexcept { return port_; }
  // Any thread.
  [[nodiscard]] nlohmann::json json() const;

 private:
  Params params_;
  bool started_ = false;
  bool holding_ = false;   // in contact by the hysteresis below
  Vec3 n_ = Vec3::Zero();  // the contact normal held
  Vec3 p_prev_ = Vec3::Zero();
  Vec3 f_env_ = Vec3::Zero();
  PortEnergy port_;
  RemoteEnergy remote_;
  std::atomic<double> port_in_J_{0.0};
  std::atomic<double> port_out_J_{0.0};
  std::atomic<double> remote_in_J_{0.0};
  std::atomic<uint64_t> held_ticks_{0};
  std::atomic<double> hold_back_max_mm_{0.0};
};

}  // namespace tele::detail
