#include "anchored_mapping.hpp"

#include "tele/core/clock.hpp"
#include "tele/core/counter.hpp"

namespace tele::detail {

AnchoredMapping::AnchoredMapping(const Profile& p, const Mailbox<Pose>& slave_hand, RtLog& log)
    : link_timeout_ns_(msToNs(p.safety.link_timeout_ms)),
      slave_hand_(slave_hand),
      log_(log),
      mapping_(TeleopParams{p.master.position_scale, deviceInBase(p), p.master.map_orientation},
               Pose{}) {}

AnchoredMapping::Step AnchoredMapping::step(const HapticSample& hs, const Conditions& c) noexcept {
  // A faulted device's pose is not the stylus: no command from it, and the arm does not jump once
  // it is back.
  if (!c.device_ok && anchored_) drop(slave_hand_.version());
  // Link down: commands resume only from the pose the slave reports once it is back.
  if (anchored_ && c.now_ns - c.last_heard_ns > link_timeout_ns_) {
    drop(slave_hand_.version());
    bump(reanchors_);
    log_.warn("link down: nothing from the slave for {:.1f} ms; re-anchoring when it is back",
              nsToMs(c.now_ns - c.last_heard_ns));
  }
  // The slave's watchdog held the arm, though we may never have seen the link go (only our
  // datagrams were lost): while it guards its resume, the anchor follows the hand it reports, so
  // that the commands it gets once it hears us again start from where the arm is held.
  if (c.resume_guard && !guarded_) bump(resume_guards_);
  guarded_ = c.resume_guard;
  if (c.resume_guard && anchored_ && slave_hand_.version() != anchored_version_) {
    drop(anchored_version_);
  }
  // The e-stop sends nothing: the anchor goes too, so that once it is cleared the arm is not sent
  // to where the stylus went.
  if (c.estop && anchored_) drop(slave_hand_.version());

  Step s;
  if (!anchored_ && !c.estop && c.device_ok && slave_hand_.version() != anchor_version_) {
    anchored_version_ = slave_hand_.version();
    if (slave_hand_.read(s.anchor)) {
      mapping_.reanchor(s.anchor);
      anchored_ = true;
      s.reanchored = true;
    }
  }
  if (anchored_) {
    s.anchored = true;
    s.target = mapping_.update(hs.X_device_stylus, hs.buttons);
  }
  return s;
}

}  // namespace tele::detail
