#include "tele/engine/command_gate.hpp"

#include <numbers>

#include "tele/core/error.hpp"
#include "tele/net/wire.hpp"

namespace tele {
namespace {

// An orientation change this large moves the commanded target even when the position did not.
constexpr double kDeadbandAngle_rad = 0.5 * std::numbers::pi / 180.0;

}  // namespace

CommandGate::CommandGate(SyncMode mode, double deadband_m) noexcept
    : mode_(mode), deadband_m_(deadband_m) {}

void CommandGate::reset(const Pose& at) noexcept {
  commanded_ = at;
  refused_ref_ = at;
  busy_ = false;
}

bool CommandGate::moved(const Pose& a, const Pose& b) const noexcept {
  return (a.p - b.p).norm() > deadband_m_ || a.q.angularDistance(b.q) > kDeadbandAngle_rad;
}

CommandGate::Decision CommandGate::onTick(const Pose& target, int64_t now_ns,
                                          uint32_t outcome_seq) noexcept {
  Decision d;
  d.from = commanded_;
  if (mode_ != SyncMode::kBlocking) {
    if (moved(target, commanded_)) {
      commanded_ = target;
      d.changed = true;
    }
    d.send = true;
    d.target = commanded_;
    return d;
  }
  if (busy_) {
    if (net::seqDiff(outcome_seq, waiting_seq_) >= 0) {
      busy_ = false;
    } else if (now_ns >= deadline_ns_) {
      busy_ = false;
      ++timeouts_;
    }
  }
  if (busy_) {
    if (moved(target, refused_ref_)) {
      refused_ref_ = target;
      ++refused_;
    }
    return d;
  }
  if (moved(target, commanded_)) {
    commanded_ = target;
    refused_ref_ = target;
    d.send = d.changed = d.gated = true;
    d.target = commanded_;
  }
  return d;
}

void CommandGate::unsent(const Decision& d) noexcept {
  commanded_ = d.from;
}

void CommandGate::sent(uint32_t seq, int64_t deadline_ns) noexcept {
  busy_ = true;
  waiting_seq_ = seq;
  deadline_ns_ = deadline_ns;
}

}  // namespace tele
