// The master's haptic-thread components on their own, on virtual time and without a socket:
// HapticForce (FT ring to force, delays, fades) and AnchoredMapping (the anchor and its drops).
#include <doctest/doctest.h>

#include <vector>

#include "anchored_mapping.hpp"
#include "haptic_force.hpp"
#include "local_model.hpp"
#include "passivity.hpp"
#include "tele/config/profile.hpp"
#include "tele/core/clock.hpp"

using namespace tele;

namespace {

constexpr int64_t kT0 = 100'000'000'000;
constexpr int64_t kPeriod = 1'000'000;

// A device that records the forces it is given.
struct RecordingDevice final : HapticDevice {
  HapticSample read(int64_t) noexcept override { return {}; }
  DeviceStatus writeForce(const Vec3& f, int64_t) noexcept override {
    forces.push_back(f);
    return DeviceStatus::kOk;
  }
  [[nodiscard]] double maxForceN() const noexcept override { return 3.3; }
  std::vector<Vec3> forces;
};

detail::FtArrival sample(uint64_t index, int64_t sensed_ns, int64_t arrival_ns, double fx) {
  detail::FtArrival a;
  a.sample.sample_index = index;
  a.sample.sensed_ns = sensed_ns;
  a.sample.w_sensor.force_N = Vec3(fx, 0, 0);
  a.arrival_ns = a.ready_ns = arrival_ns;
  return a;
}

// A HapticForce on a virtual clock, with its rings and mailboxes and a recording device.
struct HapticForceBench {
  explicit HapticForceBench(Profile profile = loadProfile("default", {}))
      : p(std::move(profile)), force(p, dev.maxForceN(), kPeriod, ring, sync, live, log) {}
  VirtualClock clock{kT0};
  ScopedVirtualClock use{clock};
  const Profile p;
  SpscRing<detail::FtArrival> ring{64};
  Mailbox<net::ClockEstimate> sync;
  Mailbox<HapticLive> live;
  RtLog log;
  RecordingDevice dev;
  detail::HapticForce force;
};

}  // namespace

TEST_CASE("HapticForce renders the newest sample, times it, and fades a stale stream to zero") {
  HapticForceBench bench;
  auto& [clock, use, p, ring, sync, live, log, dev, force] = bench;
  net::ClockEstimate ce;
  ce.valid = true;  // the slave's clock is the master's here
  sync.write(ce);

  // Two samples in one tick: the newer one is rendered, both are timed (sensed 5 and 4 ms ago).
  REQUIRE(ring.tryPush(sample(0, kT0 - 5'000'000, kT0 - 200'000, 2.0)));
  REQUIRE(ring.tryPush(sample(1, kT0 - 4'000'000, kT0 - 100'000, 4.0)));
  uint64_t tick = 0;
  auto step = [&](bool device_ok = true) {
    const int64_t t = kT0 + static_cast<int64_t>(tick) * kPeriod;
    clock.set(t);
    (void)force.tick(TickInfo{t, t, tick++}, device_ok, dev);
  };
  step();
  const HistogramSnapshot d = force.ftDelayNs().snapshot();
  CHECK(d.count == 2);
  CHECK(d.min == 4'000'000);
  CHECK(d.max == 5'000'000);
  REQUIRE(dev.forces.size() == 1);
  CHECK(dev.forces[0].norm() > 0.0);
  CHECK(force.json()["ft_samples_superseded"] == 1);
  HapticLive l;
  REQUIRE(live.read(l));
  CHECK(l.samples == 1);
  CHECK(l.ft_delay_ms == doctest::Approx(4.0));

  // The same sample is rendered on while fresh: the force ramps to force_scale * 4 N (clamped
  // to the device), no faster than the rate limit allows.
  for (int i = 0; i < 20; ++i) step();
  const double held = dev.forces.back().norm();
  CHECK(held == doctest::Approx(std::min(p.master.force_scale * 4.0, 3.3)));
  for (size_t i = 1; i < dev.forces.size(); ++i) {
    CHECK((dev.forces[i] - dev.forces[i - 1]).norm() <=
          p.master.max_force_rate_N_per_s * 1e-3 + 1e-9);
  }

  // Silence past safety.ft_stale_ms: the force fades to zero within kFadeS, counted once.
  const size_t before = dev.forces.size();
  while (static_cast<double>(tick) * 1e-3 < p.safety.ft_stale_ms * 1e-3 + 0.02) step();
  CHECK(force.staleFades() == 1);
  CHECK(dev.forces.back().isZero());
  size_t ticks_to_zero = 0;
  for (size_t i = before; i < dev.forces.size() && !dev.forces[i].isZero(); ++i) ++ticks_to_zero;
  CHECK(ticks_to_zero <= static_cast<size_t>(p.safety.ft_stale_ms) +
                             static_cast<size_t>(detail::HapticForce::kFadeS * 1e3) + 1);
  CHECK(force.json()["fade_ms"]["count"] == 1);
}

TEST_CASE("HapticForce fades the force out while the device reports a fault") {
  HapticForceBench bench;
  auto& [clock, use, p, ring, sync, live, log, dev, force] = bench;
  for (uint64_t i = 0; i < 30; ++i) {
    const int64_t t = kT0 + static_cast<int64_t>(i) * kPeriod;
    clock.set(t);
    REQUIRE(ring.tryPush(sample(i, t - 5'000'000, t - 100'000, 4.0)));
    (void)force.tick(TickInfo{t, t, i}, i < 20, dev);  // the device faults from tick 20 on
  }
  CHECK(dev.forces[19].norm() > 0.5);
  CHECK(dev.forces.back().isZero());  // 10 faulted ticks: past kFadeS
}

TEST_CASE("AnchoredMapping anchors to the slave's hand and drops the anchor when it must") {
  const Profile p = loadProfile("default", {});
  Mailbox<Pose> slave_hand;
  RtLog log;
  detail::AnchoredMapping anchor(p, slave_hand, log);
  const HapticSample hs;
  detail::AnchoredMapping::Conditions c;
  c.now_ns = kT0;
  c.last_heard_ns = kT0;

  // Nothing from the slave yet: no anchor, no command.
  CHECK_FALSE(anchor.step(hs, c).anchored);
  Pose hand;
  hand.p = Vec3(0.4, 0.1, 0.3);
  slave_hand.write(hand);
  auto s = anchor.step(hs, c);
  CHECK(s.anchored);
  CHECK(s.reanchored);
  CHECK(s.anchor.p.isApprox(hand.p));
  CHECK(s.target.p.isApprox(hand.p));  // the stylus has not moved: the arm stays where it is
  CHECK_FALSE(anchor.step(hs, c).reanchored);

  // The link goes down: the anchor goes, counted, and comes back only with a new report.
  c.now_ns = kT0 + msToNs(p.safety.link_timeout_ms) + 1;
  CHECK_FALSE(anchor.step(hs, c).anchored);
  CHECK(anchor.reanchors() == 1);
  c.last_heard_ns = c.now_ns;
  CHECK_FALSE(anchor.step(hs, c).anchored);  // the same report as before: no anchor from it
  slave_hand.write(hand);
  CHECK(anchor.step(hs, c).reanchored);

  // The e-stop and a device fault drop it too; neither anchors while it stands, and the anchor
  // comes back from a report newer than the drop.
  c.estop = true;
  CHECK_FALSE(anchor.step(hs, c).anchored);
  slave_hand.write(hand);
  CHECK_FALSE(anchor.step(hs, c).anchored);
  c.estop = false;
  CHECK(anchor.step(hs, c).reanchored);
  c.device_ok = false;
  CHECK_FALSE(anchor.step(hs, c).anchored);
  slave_hand.write(hand);
  CHECK_FALSE(anchor.step(hs, c).anchored);
  c.device_ok = true;
  CHECK(anchor.step(hs, c).reanchored);

  // The slave's resume guard: the anchor follows the hand it reports where it holds the arm.
  c.resume_guard = true;
  CHECK(anchor.step(hs, c).anchored);  // the same report: the anchor stands
  hand.p.x() += 0.01;
  slave_hand.write(hand);
  s = anchor.step(hs, c);
  CHECK(s.reanchored);  // taken again at once, at the hand where the slave holds the arm
  CHECK(s.anchor.p.isApprox(hand.p));
  CHECK(s.target.p.isApprox(hand.p));
  CHECK(anchor.resumeGuards() == 1);
}

TEST_CASE(
    "HapticForce with a local model: a refused, replayed or late estimate never steps the "
    "force, and the passivity controller never adds any") {
  HapticForceBench bench(loadProfile("stability", {"control.architecture=local_model"}));
  auto& [clock, use, p, ring, sync, live, log, dev, force] = bench;
  detail::MasterPassivity pc({p.master.position_scale, p.master.force_scale, 1e-3, 30.0, 10.0});
  pc.useLocalBudget(true);
  force.usePassivity(&pc);
  detail::LocalModel model(p);
  pc.restart(1, Vec3::Zero());
  net::ModelUpdateMsg good;
  good.estimate_seq = 10;
  good.episodes = 1;
  good.in_contact = good.touched = true;
  good.point = Vec3(0.4, 0.1, p.world.tip_radius_m);
  good.stiffness_N_per_m = 2667.0;
  good.confidence = 0.99;
  // The measured force the fallback renders: 1 N along -x, unlike the model's.
  const double max_step = p.control.model_force_rate_N_per_s * p.master.force_scale * 1e-3;
  // The tool 2 mm into the prior's table and the stylus pushing in, slowly.
  Vec3 stylus = Vec3::Zero();
  for (uint64_t i = 0; i < 3000; ++i) {
    const int64_t t = kT0 + static_cast<int64_t>(i) * kPeriod;
    clock.set(t);
    REQUIRE(ring.tryPush(sample(i, t - 5'000'000, t - 100'000, -1.0)));
    // Hostile estimates: an out-of-bounds stiffness at 0.5 s (refused: the fallback), the good
    // one at 1 s, then the refused one replayed and a late one (both dropped).
    net::ModelUpdateMsg m = good;
    if (i == 500) {
      m.estimate_seq = 5;
      m.stiffness_N_per_m = 1e6;
      (void)model.offer(m, t);
    }
    if (i == 1000) (void)model.offer(good, t);
    if (i == 1500) {
      m.estimate_seq = 5;
      m.stiffness_N_per_m = 1e6;
      CHECK(model.offer(m, t) == detail::LocalModel::Offer::kStale);
    }
    if (i == 2000) {
      m.estimate_seq = 9;
      m.point.z() += 0.01;
      CHECK(model.offer(m, t) == detail::LocalModel::Offer::kStale);
    }
    stylus.z() -= 1e-7;
    pc.useLocalBudget(!model.fallback());
    force.renderLocal(!model.fallback(),
                      model.force(Vec3(0.4, 0.1, p.world.tip_radius_m - 0.002), true, t));
    (void)force.tick(TickInfo{t, t, i}, true, dev, stylus);
  }
  const auto j = model.json()["estimates"];
  CHECK(j["refused"].get<uint64_t>() == 1);
  CHECK(j["stale"].get<uint64_t>() == 2);
  CHECK_FALSE(model.fallback());
  // The fallback rendered the measured force (along x), and came back to the model (along z).
  CHECK(std::abs(dev.forces[999].x()) > 0.2);
  CHECK(dev.forces.back().z() ==
        doctest::Approx(2667.0 * 0.002 * p.master.force_scale).epsilon(0.02));
  // No step: every switch and every change of the model at the bound's rate.
  double step_max = 0.0;
  for (size_t i = 1; i < dev.forces.size(); ++i) {
    step_max = std::max(step_max, (dev.forces[i] - dev.forces[i - 1]).norm());
  }
  CHECK(step_max <= max_step + 1e-9);
}
