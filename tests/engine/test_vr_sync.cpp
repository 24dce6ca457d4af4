// The VR display's synchronisation (VrSync) against a simulated arm in virtual time: commands
// reach the arm after a fixed transfer time, the arm's motions and states come back as the slave
// engine reports them, the display steps at 60 Hz.
#include "tele/engine/vr_sync.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "tele/config/profile.hpp"
#include "tele/core/clock.hpp"
#include "tele/sim/sim_arm.hpp"

using namespace tele;

namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int64_t kTransfer = 5 * kMs;  // master -> slave, each way

double minimumJerk(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}

// A slave in virtual time: SimArm at 1 kHz, commands applied kTransfer after they were sent,
// motion reports and arm states handed straight to the VrSync (the way back is instant here).
struct VirtualSlave {
  explicit VirtualSlave(const SimArmParams& params) : arm(params) {}

  struct InFlight {
    uint32_t seq;
    int64_t sent_ns;
    Pose target;
    bool report;
  };

  void send(uint32_t seq, int64_t sent_ns, const Pose& target, bool report) {
    in_flight.push_back({seq, sent_ns, target, report});
  }

  // One control tick at `now`.
  void tick(int64_t now, VrSync& sync) {
    arm.update(now);
    if (moving && !arm.state().moving) {
      report(net::MotionEvent::kCompleted, now, sync);
      moving = false;
    }
    while (!in_flight.empty() && in_flight.front().sent_ns + kTransfer <= now) {
      const InFlight c = in_flight.front();
      in_flight.erase(in_flight.begin());
      const Pose before = arm.state().X_base_hand;
      const CommandResult r = arm.commandHandPose(c.target, now);
      if (r == CommandResult::kUnchanged && c.report) {
        net::MotionReportMsg m;
        m.event = net::MotionEvent::kUnchanged;
        m.command_seq = c.seq;
        sync.motionReport(m);
      }
      if (r != CommandResult::kAccepted) continue;
      const bool starts = !moving;
      moving = true;
      if (starts) start_ns = now;
      cmd = c;
      segment_ns = now;
      p_segment = before.p;
      L_mm = (c.target.p - before.p).norm() * 1e3;
      if (starts) report(net::MotionEvent::kStarted, now, sync);
    }
    if ((now / kMs) % 10 == 0) {
      net::ArmStateMsg s;
      s.sampled_ns = now;
      s.X_base_hand = arm.state().X_base_hand;
      s.moving = arm.state().moving;
      sync.armState(s);
    }
  }

  void report(net::MotionEvent e, int64_t now, VrSync& sync) const {
    net::MotionReportMsg m;
    m.event = e;
    m.command_seq = cmd.seq;
    m.command_sent_ns = cmd.sent_ns;
    m.command_received_ns = cmd.sent_ns + kTransfer;
    m.motion_start_ns = start_ns;
    m.segment_start_ns = segment_ns;
    m.event_ns = now;
    m.p_segment_start = p_segment;
    m.L_mm = L_mm;
    sync.motionReport(m);
  }

  SimArm arm;
  std::vector<InFlight> in_flight;
  bool moving = false;
  InFlight cmd{};
  int64_t start_ns = 0, segment_ns = 0;
  Vec3 p_segment = Vec3::Zero();
  double L_mm = 0.0;
};

Profile syncProfile(const std::string& mode) {
  return loadProfile("default", {"sync.mode=" + mode});
}

struct Harness {
  explicit Harness(const Profile& p, double noise_s = 0.0)
      : slave([&] {
          SimArmParams a;
          a.motion_noise_s = noise_s;
          a.seed = 3;
          return a;
        }()),
        sync(p, clock) {
    net::ClockEstimate ce;
    ce.valid = true;
    ce.rtt_ns = 2 * kTransfer;
    clock.write(ce);
    home = slave.arm.state().X_base_hand;
  }

  // Runs until `end` in 1 ms ticks; `command(now)` gives the operator's target (or nothing).
  template <typename F>
  void run(int64_t end, F command) {
    for (; now <= end; now += kMs) {
      Pose target;
      bool gated = false;
      if (command(now, target, gated)) {
        ++seq;
        slave.send(seq, now, target, gated);
        const bool changed = !have_last || !target.p.isApprox(last.p, 1e-12);
        sync.commandSent(seq, now, target, changed);
        last = target;
        have_last = true;
      }
      slave.tick(now, sync);
      if (now >= next_frame) {
        Pose shown;
        (void)sync.step(now, shown);
        next_frame += 16'666'667;
      }
    }
  }

  Mailbox<net::ClockEstimate> clock;
  VirtualSlave slave;
  VrSync sync;
  Pose home;
  int64_t now = kMs;
  int64_t next_frame = kMs;
  uint32_t seq = 0;
  Pose last;
  bool have_last = false;
};

// A continuous 60 mm reach and back, streamed every millisecond.
bool reach(const Pose& home, int64_t now, Pose& target) {
  const double t = nsToS(now) - 0.2;
  target = home;
  const double out = minimumJerk(t / 1.5), back = minimumJerk((t - 2.5) / 1.5);
  target.p.x() += 0.06 * (out - back);
  return true;
}

}  // namespace

TEST_CASE("predictive display follows the real arm; the unsynchronised one leads it") {
  Harness off(syncProfile("off"));
  off.run(6000 * kMs, [&](int64_t t, Pose& target, bool&) { return reach(off.home, t, target); });
  Harness pred(syncProfile("predictive"));
  pred.run(6000 * kMs, [&](int64_t t, Pose& target, bool&) { return reach(pred.home, t, target); });

  const auto mo = off.sync.metrics(0, 0);
  const auto mp = pred.sync.metrics(0, 0);
  INFO("off " << mo["discrepancy_mm"].dump() << "\npredictive " << mp["discrepancy_mm"].dump());
  CHECK(mo["discrepancy_mm"]["count"].get<uint64_t>() > 400);
  CHECK(mo["discrepancy_mm_p95"].get<double>() > 10.0);
  // The replica runs the arm's own law with its model: it differs by the frame quantisation only.
  CHECK(mp["discrepancy_mm_p95"].get<double>() < 0.2 * mo["discrepancy_mm_p95"].get<double>());
  CHECK(mp["discrepancy_mm_p95"].get<double>() < 2.0);
  // Both motions (out and back) completed and were matched to the display's arrival.
  CHECK(mp["motions_completed"] == 2);
  CHECK(mp["arrival_error_ms"]["unmatched"] == 0);
  CHECK(mp["arrival_error_ms_p95"].get<double>() < 20.0);
  // Unsynchronised, the VR arm arrives half a second before the real one or more.
  CHECK(mo["arrival_error_ms"]["mean_signed"].get<double>() < -400.0);
}

TEST_CASE("blocking display arrives with the real arm: Tvr + t = Tro + Ttr") {
  Harness h(syncProfile("blocking"));
  // One gated command per motion, the next only after the outcome, as the CommandGate does.
  const double steps_mm[] = {10, 40, -25, 60, -70, 5};
  size_t next = 0;
  uint32_t waiting = 0;
  Pose target = h.home;
  h.run(20000 * kMs, [&](int64_t, Pose& out, bool& gated) {
    if (waiting != 0 && h.sync.outcomeSeq() != waiting) return false;
    if (next == std::size(steps_mm)) return false;
    target.p.y() += steps_mm[next++] * 1e-3;
    out = target;
    gated = true;
    waiting = h.seq + 1;
    return true;
  });
  const auto m = h.sync.metrics(0, 0);
  INFO(m.dump());
  REQUIRE(m["motions_completed"] == std::size(steps_mm));
  // The model is the sim arm's and the transfer is known: only the 60 Hz frame grid is left.
  CHECK(m["arrival_error_ms"]["max_abs"].get<double>() <= 18.0);
  for (const auto& r : m["motions"]) {
    CHECK(r["Tvr_s"].get<double>() == doctest::Approx(20.0 / 60.0).epsilon(0.05));
    CHECK(r["t_s"].get<double>() ==
          doctest::Approx(r["Tro_pred_s"].get<double>() + r["Ttr_pred_ms"].get<double>() / 1e3 -
                          r["Tvr_s"].get<double>()));
    CHECK(r["Tro_s"].get<double>() == doctest::Approx(r["Tro_pred_s"].get<double>()).epsilon(0.01));
  }
  CHECK(m["vr_too_slow"] == 0);
}

TEST_CASE("online model: from a and b doubled to within 5 % in 20 motions") {
  const MotionModel truth;
  Profile p = syncProfile("blocking");
  p.sync.model_a_s_per_mm = 2 * truth.a_s_per_mm;
  p.sync.model_b_s = 2 * truth.b_s;
  Harness w(p, 0.005);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> L(2.0, 60.0);
  uint32_t waiting = 0;
  int motions = 0;
  Pose target = w.home;
  double sign = 1.0;
  w.run(120000 * kMs, [&](int64_t, Pose& out, bool& gated) {
    if (waiting != 0 && w.sync.outcomeSeq() != waiting) return false;
    if (motions == 20) return false;
    // Back and forth along y so the arm stays near home.
    sign = -sign;
    target.p.y() = w.home.p.y() + sign * 0.5e-3 * L(rng);
    out = target;
    gated = true;
    waiting = w.seq + 1;
    ++motions;
    return true;
  });
  const auto m = w.sync.metrics(0, 0);
  REQUIRE(m["motions_completed"] == 20);
  CHECK(m["model"]["updates"] == 20);
  const double a = m["model"]["a_s_per_mm"], b = m["model"]["b_s"];
  CHECK(std::abs(a / truth.a_s_per_mm - 1.0) < 0.05);
  CHECK(std::abs(b / truth.b_s - 1.0) < 0.05);
}

TEST_CASE("predictive: the observer corrects the replica for a motion's unknown timing") {
  // The arm's per-motion duration noise (20 ms sd here) is unknown to the replica; the arm
  // states it reports show the error, and the observer takes most of it out.
  double p95[2] = {0, 0};
  const double gains[2] = {0.0, 0.2};
  for (int i = 0; i < 2; ++i) {
    Profile p = syncProfile("predictive");
    p.sync.observer_gain = gains[i];
    Harness h(p, 0.02);
    h.run(6000 * kMs, [&](int64_t t, Pose& target, bool&) { return reach(h.home, t, target); });
    p95[i] = h.sync.metrics(0, 0)["discrepancy_mm_p95"].get<double>();
  }
  INFO("p95 without the observer " << p95[0] << " mm, with " << p95[1] << " mm");
  CHECK(p95[0] > 0.5);
  CHECK(p95[1] < 0.5 * p95[0]);
}
