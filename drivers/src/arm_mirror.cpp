#include "tele/drivers/arm_mirror.hpp"

namespace tele {

MirroredArm::View::View(const Mailbox<ArmState>& mailbox, const ArmState& initial,
                        const Pose& home) noexcept
    : mailbox_(mailbox), cache_(initial), home_(home) {}

CommandResult MirroredArm::View::commandHandPose(const Pose& /*X_base_hand_target*/,
                                                 int64_t /*now_ns*/) noexcept {
  return CommandResult::kInvalid;
}

DeviceStatus MirroredArm::View::update(int64_t /*now_ns*/) noexcept {
  return DeviceStatus::kOk;
}

void MirroredArm::View::hold(int64_t /*now_ns*/) noexcept {}

const ArmState& MirroredArm::View::state() const noexcept {
  // A failed read (writer mid-publication for the whole retry budget) keeps the previous copy,
  // which is whole and at most one publication old.
  ArmState newest;
  if (mailbox_.read(newest)) cache_ = newest;
  return cache_;
}

MirroredArm::MirroredArm(RobotArm& inner) noexcept
    : inner_(inner), view_(mailbox_, inner.state(), inner.homePose()) {
  // Readers see a whole state from the start, even before open().
  publish();
}

void MirroredArm::open() {
  inner_.open();
  publish();
}

void MirroredArm::close() {
  inner_.close();
}

CommandResult MirroredArm::commandHandPose(const Pose& X_base_hand_target,
                                           int64_t now_ns) noexcept {
  return inner_.commandHandPose(X_base_hand_target, now_ns);
}

DeviceStatus MirroredArm::update(int64_t now_ns) noexcept {
  const DeviceStatus s = inner_.update(now_ns);
  publish();
  return s;
}

void MirroredArm::hold(int64_t now_ns) noexcept {
  inner_.hold(now_ns);
  publish();
}

void MirroredArm::setSpeedLimits(double max_hand_speed_m_per_s, double max_joint_speed_rad_per_s) {
  inner_.setSpeedLimits(max_hand_speed_m_per_s, max_joint_speed_rad_per_s);
}

void MirroredArm::publish() noexcept {
  mailbox_.write(inner_.state());
}

}  // namespace tele
