// Thread-safe read-only mirror of a robot arm, for observers on other threads.
//
// The control thread owns a RobotArm and steps it; another thread (the slave's camera thread,
// rendering the arm with SimCamera) must see its state without a data race. MirroredArm wraps
// the arm and is used in its place by the owner: every RobotArm call forwards to the inner arm,
// and after open(), update() and hold() the inner arm's state is published into a latest-value
// mailbox (tele::Mailbox, a seqlock). view() is a RobotArm for exactly one reader thread: its
// state() is the newest published state, never torn, and it refuses every command.
//
//   tele::SimArm sim(tele::SimArmParams{});
//   tele::MirroredArm arm(sim);                        // the control thread uses `arm`
//   tele::SimCamera cam(arm.view(), cell, params);     // the camera thread reads the view
//   arm.update(now_ns);                                // control thread: steps and publishes
//   cam.capture(now_ns, image);                        // camera thread: reads view().state()
#pragma once

#include <cstdint>

#include "tele/core/types.hpp"
#include "tele/drivers/robot_arm.hpp"
#include "tele/threads/mailbox.hpp"

namespace tele {

class MirroredArm final : public RobotArm {
 public:
  // The arm as seen from one other thread: the newest published state, and no control.
  class View final : public RobotArm {
   public:
    // Refuses: returns kInvalid and never moves anything. Real-time safe.
    CommandResult commandHandPose(const Pose& X_base_hand_target, int64_t now_ns) noexcept override;
    // Do nothing: the owner steps the arm. Real-time safe.
    DeviceStatus update(int64_t now_ns) noexcept override;
    void hold(int64_t now_ns) noexcept override;
    // Refreshes a cached copy from the mailbox and returns it; keeps the previous copy when a
    // write is in progress for the mailbox's whole retry budget. The reference stays valid and
    // unchanged until the next call. One reader thread only. Real-time safe.
    [[nodiscard]] const ArmState& state() const noexcept override;
    // The inner arm's home pose, captured when the mirror was built. Real-time safe, any thread.
    [[nodiscard]] Pose homePose() const noexcept override { return home_; }

   private:
    friend class MirroredArm;
    View(const Mailbox<ArmState>& mailbox, const ArmState& initial, const Pose& home) noexcept;

    const Mailbox<ArmState>& mailbox_;
    mutable ArmState cache_;
    Pose home_;
  };

  // Wraps `inner` (which must outlive the mirror) and publishes its current state. Call on the
  // thread that owns `inner`, before any reader starts.
  explicit MirroredArm(RobotArm& inner) noexcept;
  MirroredArm(const MirroredArm&) = delete;
  MirroredArm& operator=(const MirroredArm&) = delete;

  // Forward to the inner arm; open() then publishes its state. Owner thread, not real-time.
  void open() override;
  void close() override;
  // Forwards to the inner arm (no publication: the next update() publishes). Real-time safe.
  CommandResult commandHandPose(const Pose& X_base_hand_target, int64_t now_ns) noexcept override;
  // Forward to the inner arm, then publish its state for the view. Owner thread. Real-time safe.
  DeviceStatus update(int64_t now_ns) noexcept override;
  void hold(int64_t now_ns) noexcept override;
  // Forwards to the inner arm. Owner thread, not real-time.
  void setSpeedLimits(double max_hand_speed_m_per_s, double max_joint_speed_rad_per_s) override;
  // The inner arm's live state. Owner thread only (readers use view()). Real-time safe.
  [[nodiscard]] const ArmState& state() const noexcept override { return inner_.state(); }
  // Forwards to the inner arm. Real-time safe.
  [[nodiscard]] Pose homePose() const noexcept override { return inner_.homePose(); }

  // The read-only view for one reader thread; lives as long as the mirror. Real-time safe.
  [[nodiscard]] const RobotArm& view() const noexcept { return view_; }
  // States published so far (1 after construction). Real-time safe, any thread.
  [[nodiscard]] uint64_t publications() const noexcept { return mailbox_.version(); }

 private:
  // Copies the inner arm's state into the mailbox. Owner thread. Real-time safe.
  void publish() noexcept;

  RobotArm& inner_;
  Mailbox<ArmState> mailbox_;
  View view_;
};

}  // namespace tele
