// The master's stylus-to-arm mapping and its anchor, on the haptic thread: commands go out only
// while the mapping is anchored to the hand pose the slave reports, so that the arm never jumps.
// The anchor drops when the haptic device faults, when the link is down (nothing heard for
// safety.link_timeout_ms), while the e-stop stands, and when the slave's watchdog holds the arm
// (its resume guard) and reports the hand where it holds it; a new anchor is taken from the next
// hand the slave reports once none of those holds.
//
//   AnchoredMapping anchor(profile, link.slaveHand(), rtlog);
//   const AnchoredMapping::Step s = anchor.step(hs, {dev_ok, estop, guard, now, last_heard});
//   if (s.reanchored) { gate.reset(s.anchor); vr.resync(); }
//   if (s.anchored) send(s.target);
//
// Threads: step() on the haptic thread only (real-time safe); the counts from any thread.
#pragma once

#include <atomic>
#include <cstdint>

#include "tele/config/profile.hpp"
#include "tele/core/teleop_mapping.hpp"
#include "tele/drivers/haptic_device.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/rt_log.hpp"

namespace tele::detail {

class AnchoredMapping {
 public:
  // What the rest of the engine knows this tick.
  struct Conditions {
    bool device_ok = true;      // the device's read succeeded
    bool estop = false;         // the e-stop is requested here or reported engaged by the slave
    bool resume_guard = false;  // the slave's watchdog guards its resume
    int64_t now_ns = 0;
    int64_t last_heard_ns = 0;  // the newest valid datagram from the slave
  };
  struct Step {
    bool anchored = false;    // `target` is a command to send
    bool reanchored = false;  // the anchor was taken this tick, at the slave's hand `anchor`
    Pose anchor;
    Pose target;
  };

  // `slave_hand`: the hand pose the slave reports (the receive thread writes it).
  AnchoredMapping(const Profile& p, const Mailbox<Pose>& slave_hand, RtLog& log);

  Step step(const HapticSample& hs, const Conditions& c) noexcept;

  // Any thread.
  [[nodiscard]] uint64_t reanchors() const noexcept { return reanchors_.load(); }
  [[nodiscard]] uint64_t resumeGuards() const noexcept { return resume_guards_.load(); }

 private:
  void drop(uint64_t wait_from_version) noexcept {
    anchored_ = false;
    anchor_version_ = wait_from_version;
  }

  const int64_t link_timeout_ns_;
  const Mailbox<Pose>& slave_hand_;
  RtLog& log_;
  TeleopMapping mapping_;
  bool anchored_ = false;
  uint64_t anchor_version_ = 0;             // slave_hand version the anchor waits to change from
  uint64_t anchored_version_ = 0;           // slave_hand version the current anchor was taken at
  bool guarded_ = false;                    // the slave's resume guard, as last seen
  std::atomic<uint64_t> reanchors_{0};      // anchors dropped because the link went down
  std::atomic<uint64_t> resume_guards_{0};  // times the slave's resume guard went up
};

}  // namespace tele::detail
