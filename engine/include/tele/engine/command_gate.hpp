// Which operator targets become commands, per sync mode (the haptic thread's side of sync.mode).
//
// The commanded target follows the operator's hand only once it has moved sync.deadband_mm away
// from it, so stylus tremor does not keep the arm replanning and a still hand lets a motion end.
//   off, predictive  a command every command tick (the newest commanded target): streaming;
//   blocking         the paper's method: a command goes out only while the gate is idle; it is
//                    then busy until the slave reports that command's outcome (arrived, stopped,
//                    unchanged or refused), or until its deadline (a lost report): a timeout.
//                    Hand motion while busy is refused and counted, one per deadband moved, and
//                    never queued: when the gate opens, the hand's pose then is what goes out.
//
//   tele::CommandGate gate(tele::SyncMode::kBlocking, 0.001);
//   gate.reset(anchor_pose);
//   auto d = gate.onTick(target, now_ns, outcome_seq);   // haptic thread, every command tick
//   if (d.send) { seq = send(d.target); if (d.gated) gate.sent(seq, deadline_ns); }
//
// One thread (the haptic thread). Everything is real-time safe.
#pragma once

#include <cstdint>
#include <string>

#include "tele/config/modes.hpp"
#include "tele/core/types.hpp"

namespace tele {

class CommandGate {
 public:
  struct Decision {
    bool send = false;     // send a command with `target` now
    bool changed = false;  // the commanded target moved: a new operation, not a repeat
    bool gated = false;    // blocking: the sender waits for this command's outcome
    Pose target;
    Pose from;  // the target commanded before this one
  };

  CommandGate(SyncMode mode, double deadband_m) noexcept;

  // Starts over at `at` (the arm's pose, after anchoring): idle, nothing commanded beyond it.
  void reset(const Pose& at) noexcept;
  // One command tick with the operator's target. `outcome_seq`: the highest command seq whose
  // outcome the slave has reported.
  Decision onTick(const Pose& operator_target, int64_t now_ns, uint32_t outcome_seq) noexcept;
  // Blocking: the gated command went out as `seq`; busy until its outcome or `deadline_ns`.
  void sent(uint32_t seq, int64_t deadline_ns) noexcept;
  // Blocking: the gated command `d` could not be sent; the next tick tries again.
  void unsent(const Decision& d) noexcept;

  [[nodiscard]] bool busy() const noexcept { return busy_; }
  [[nodiscard]] uint64_t refused() const noexcept { return refused_; }
  [[nodiscard]] uint64_t timeouts() const noexcept { return timeouts_; }
  [[nodiscard]] SyncMode mode() const noexcept { return mode_; }

 private:
  [[nodiscard]] bool moved(const Pose& a, const Pose& b) const noexcept;

  SyncMode mode_;
  double deadband_m_;
  Pose commanded_;
  Pose refused_ref_;  // hand pose at the last refusal (or send): the next refusal is a deadband on
  bool busy_ = false;
  uint32_t waiting_seq_ = 0;
  int64_t deadline_ns_ = 0;
  uint64_t refused_ = 0;
  uint64_t timeouts_ = 0;
};

}  // namespace tele
