// What the master's threads hand to a display (the operator window, or an integrator's own),
// lock-free: the newest camera frame, the VR arm's displayed hand pose, the commanded target, the
// real arm's newest reported state and the haptic loop's live values. The engine writes; one
// display thread reads, at its own pace, and never makes an engine thread wait.
//
//   master.enableDisplay();  // before start(): frames go to the feed, not the headless compositor
//   master.start();
//   tele::DisplayFeed& feed = master.display();
//   if (const tele::video::RgbFrame* f = feed.video() ? feed.video()->take() : nullptr) show(*f);
//   tele::Pose hand; if (feed.shown_hand.read(hand)) drawArm(hand);
#pragma once

#include <memory>

#include "tele/core/types.hpp"
#include "tele/net/wire.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/video/frame_exchange.hpp"

namespace tele {

// The haptic loop's newest values, written every tick.
struct HapticLive {
  Vec3 force_device_N = Vec3::Zero();   // the force rendered this tick (device frame)
  int64_t written_ns = 0;               // master clock, when it was written
  Vec3 ft_force_base_N = Vec3::Zero();  // the newest FT sample's force (base frame)
  double ft_delay_ms = 0.0;             // its sensing to the tick that first rendered it
  bool ft_delay_valid = false;          // false until the clocks are synchronised
  uint64_t samples = 0;                 // FT samples rendered so far
};

class DisplayFeed {
 public:
  // Camera frames from the render stage; null unless the display was enabled with video on.
  [[nodiscard]] video::FrameExchange* video() noexcept { return video_.get(); }
  [[nodiscard]] const video::FrameExchange* video() const noexcept { return video_.get(); }

  Mailbox<Pose> shown_hand;             // the VR arm's displayed hand (sync.mode), render stage
  Mailbox<Pose> hand_target;            // the commanded hand target, haptic loop
  Mailbox<net::ArmStateMsg> arm_state;  // the real arm's newest reported state, receive thread
  Mailbox<HapticLive> haptic;           // haptic loop

  // Allocates the frame exchange (three frames of max_width x max_height). Before start().
  void enableVideo(int max_width, int max_height) {
    video_ = std::make_unique<video::FrameExchange>(max_width, max_height);
  }

 private:
  std::unique_ptr<video::FrameExchange> video_;
};

}  // namespace tele
