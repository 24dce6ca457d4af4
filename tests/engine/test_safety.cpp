// The watchdog and the safety limits of the engines (docs/safety.md): the slave holds the arm
// when the master goes silent and resumes when it is back, the master fades and ramps the force,
// each slave limit (workspace, hand and joint speed, contact force) triggers, is counted and is
// not violated, and the e-stop latches until cleared.
//
// Two kinds of test: both engines in this process (secure, as deployed), and a slave driven by a
// stand-in master on a plain socket (security.insecure), which sends exactly what a test asks.
#include <doctest/doctest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "free_port.hpp"
#include "rt_guard.hpp"
#include "tele/core/clock.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/net/wire.hpp"
#include "tele/sim/sim_setup.hpp"
#include "test_keys.hpp"
#include "wait_for.hpp"

using namespace tele;
using tele::test::waitFor;

namespace {

// The sanitizer builds run these on a busy 2-core machine, where a loop's tick may come tens of
// milliseconds late and the loops run several times slower than on an idle one. Waits have
// deadlines that only bound a hung test; a figure measured on the real clock (a stop delay, a
// fade) may be late by up to kTickSlackMs; tests that count watchdog stops or fades exactly give
// the watchdog timeouts long enough that a stall does not trip it.
constexpr double kWaitS = 60.0;
constexpr double kTickSlackMs = 500.0;

std::vector<std::string> withBase(std::vector<std::string> base,
                                  const std::vector<std::string>& extra) {
  base.insert(base.end(), extra.begin(), extra.end());
  return base;
}

// Both engines on loopback, secured as deployed, without video.
Profile sessionProfile(const std::vector<std::string>& extra = {}) {
  return loadProfile("default",
                     withBase({"link.enabled=false", "net.slave_control_port=0",
                               "net.slave_video_port=0", "realtime.lock_memory=false",
                               "video.enabled=false", "security.key_dir=" + test::keyDir()},
                              extra));
}

// A slave alone, for the stand-in master: plain datagrams, and a link timeout long enough that
// the watchdog stays out of tests about other limits.
Profile rawProfile(const std::vector<std::string>& extra = {}) {
  return loadProfile("default", withBase({"link.enabled=false", "net.slave_control_port=0",
                                          "net.slave_video_port=0", "realtime.lock_memory=false",
                                          "video.enabled=false", "security.insecure=true",
                                          "safety.link_timeout_ms=60000"},
                                         extra));
}

struct Session {
  explicit Session(const Profile& p)
      : profile(p), slave_dev(p), slave(p, slave_dev.mirrored, slave_dev.fts) {
    slave.start();
    profile.net.slave_control_port = slave.controlPort();
    master_dev = std::make_unique<SimMasterDevices>(profile);
    master = std::make_unique<MasterEngine>(profile, master_dev->op);
    master_dev->op.watch(&master->operatorView());
    master->start();
  }
  Profile profile;
  SimSlaveDevices slave_dev;
  SlaveEngine slave;
  std::unique_ptr<SimMasterDevices> master_dev;
  std::unique_ptr<MasterEngine> master;
};

// A master on a plain UDP socket: sends what the test asks, keeps what the slave sends back.
struct FakeMaster {
  explicit FakeMaster(uint16_t slave_port)
      : ch(io, "127.0.0.1", 0, "fake master"),
        to(net::resolvePeer("127.0.0.1", slave_port, "slave")) {
    ch.startReceiving([this](std::span<const uint8_t> d, const net::PeerAddress&, int64_t) {
      net::Message m;
      if (net::decode(d, m) != net::DecodeError::kOk) return;
      if (const auto* s = std::get_if<net::SafetyStateMsg>(&m.payload)) {
        safety = *s;
        ++safety_states;
      } else if (const auto* r = std::get_if<net::MotionReportMsg>(&m.payload)) {
        if (r->event == net::MotionEvent::kRefused) ++refusals;
      }
    });
  }
  void send(const net::Payload& payload, int64_t sender_ns = 0) {
    std::array<uint8_t, net::kMaxDatagram> buf{};
    const size_t n = net::encode(
        net::Header{net::typeOf(payload), ++seq, sender_ns ? sender_ns : nowNs()}, payload, buf);
    REQUIRE(ch.sendTo({buf.data(), n}, to));
  }
  void command(const Vec3& p_base, uint32_t flags = 0) {
    Pose X = home;
    X.p = p_base;
    send(net::CommandMsg{X, 0, flags});
  }
  // Takes in what has arrived; true, for use in waitFor.
  bool poll() {
    io.poll();
    io.restart();
    return true;
  }

  asio::io_context io;
  net::UdpChannel ch;
  net::PeerAddress to;
  uint32_t seq = 0;
  Pose home = ArmKinematics(ArmGeometry{}).forward(ArmGeometry{}.q_home);
  net::SafetyStateMsg safety;
  uint64_t safety_states = 0;
  uint64_t refusals = 0;
};

// An arm whose controller ignores speed limits: it plans at the motion model's pace whatever it
// is told, so only the slave's measured check stands between it and the limit.
class UnlimitedArm final : public RobotArm {
 public:
  explicit UnlimitedArm(RobotArm& inner) : inner_(inner) {}
  CommandResult commandHandPose(const Pose& X, int64_t now_ns) noexcept override {
    return inner_.commandHandPose(X, now_ns);
  }
  DeviceStatus update(int64_t now_ns) noexcept override { return inner_.update(now_ns); }
  void hold(int64_t now_ns) noexcept override { inner_.hold(now_ns); }
  void setSpeedLimits(double, double) override {}
  [[nodiscard]] const ArmState& state() const noexcept override { return inner_.state(); }
  [[nodiscard]] Pose homePose() const noexcept override { return inner_.homePose(); }

 private:
  RobotArm& inner_;
};

// A slave alone with its simulated devices (its arm `unlimited` or not), and the stand-in master
// introduced to it.
struct RawSlave {
  explicit RawSlave(const Profile& p, bool unlimited_arm = false)
      : profile(p),
        dev(p),
        unlimited(dev.mirrored),
        slave(p, unlimited_arm ? static_cast<RobotArm&>(unlimited) : dev.mirrored, dev.fts) {
    slave.start();
    master = std::make_unique<FakeMaster>(slave.controlPort());
    master->send(net::HeartbeatMsg{net::Role::kMaster, 0, Pose{}});
    REQUIRE(waitFor([&] { return master->poll() && slave.status().link_state == LinkState::kUp; },
                    kWaitS));
  }
  // Waits until the hand is within 1 mm of p_base (and at rest), polling the stand-in master.
  bool reaches(const Vec3& p_base, double timeout_s = kWaitS) {
    return waitFor(
        [&] {
          master->poll();
          const SlaveStatus st = slave.status();
          return !st.moving && (st.X_base_hand.p - p_base).norm() < 1e-3;
        },
        timeout_s);
  }
  Profile profile;
  SimSlaveDevices dev;
  UnlimitedArm unlimited;
  SlaveEngine slave;
  std::unique_ptr<FakeMaster> master;
};

}  // namespace

TEST_CASE("the slave's watchdog holds the arm when the master goes silent; a new master resumes") {
  // A link timeout of 1 s (the default is 100 ms): the one stop counted is the master's going.
  Session s(sessionProfile({"safety.link_timeout_ms=1000"}));
  // The operator's commands flowing and the arm moving under them.
  REQUIRE(waitFor(
      [&] { return s.slave.status().commands_received > 300 && s.slave.status().moving; }, kWaitS));
  test::rtGuardReset();
  s.master->stop();
  REQUIRE(waitFor(
      [&] {
        const SlaveStatus st = s.slave.status();
        return st.watchdog_stops == 1 && st.link_state == LinkState::kDown && !st.moving;
      },
      kWaitS));
  const test::RtGuardCounts held_counts = test::rtGuardCounts();
  CHECK(s.slave.status().last_stop == "watchdog");
  // At rest where it was held: time passes (FT samples) and the hand does not move (the arm in
  // physics settles on the held pose within micrometres).
  const Pose held = s.slave.status().X_base_hand;
  const uint64_t ft = s.slave.status().ft_samples_sent;
  REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > ft + 300; }, kWaitS));
  CHECK((s.slave.status().X_base_hand.p - held.p).norm() < 1e-5);
  CHECK_FALSE(s.slave.status().moving);

  // A master restarted (a new engine, a new port): the slave takes it as its master, the arm
  // obeys it again, and its first command asks for the pose the arm was held at.
  SimMasterDevices dev2(s.profile);
  MasterEngine master2(s.profile, dev2.op);
  dev2.op.watch(&master2.operatorView());
  master2.start();
  const uint64_t received = s.slave.status().commands_received;
  REQUIRE(waitFor(
      [&] {
        const SlaveStatus st = s.slave.status();
        return st.watchdog_resumes == 1 && st.link_state == LinkState::kUp &&
               st.commands_received > received + 300;
      },
      kWaitS));
  master2.stop();
  s.slave.stop();
  const auto m = s.slave.metrics();
  CHECK(m["watchdog_stops"] == 1);
  CHECK(m["watchdog"]["stops"] == 1);
  CHECK(m["watchdog"]["resumes"] == 1);
  CHECK(m["link"]["master_changes"] == 2);
  CHECK(m["safety"]["stops"].get<uint64_t>() >= 1);
  // Held after the link timeout from the last valid datagram from the master, at the control
  // tick that saw it (within a millisecond on an idle machine; a busy one may delay the tick).
  const auto& d = m["watchdog"]["stop_delay_ms"];
  REQUIRE(d["count"] == 1);
  CHECK(d["max"].get<double>() > s.profile.safety.link_timeout_ms);
  CHECK(d["max"].get<double>() <= s.profile.safety.link_timeout_ms + kTickSlackMs);
  // No jump: the new master re-anchored to the held pose.
  const auto& r = m["watchdog"]["resume_offset_mm"];
  REQUIRE(r["count"] == 1);
  CHECK(r["max"].get<double>() < 2.0);
  CHECK(master2.metrics()["reanchors"] == 0);  // anchored once, at its start
  if (test::rtGuardActive()) {
    // The watchdog's stop (hold, log, safety report) stayed real-time safe.
    CHECK(held_counts.total() == 0);
  }
}

TEST_CASE("the force fades within 10 ms when the FT stream stops, and ramps in when it returns") {
  // A steady force (an untared bias: 8 N on the sensor, 2 N on the hand) and a slow rate limit:
  // at 50 N/s alone the fade would take 40 ms, so the 10 ms fade sets its own pace; the
  // ramp-in after the return keeps to the limit. The stream is stale after 1 s and the link
  // down after 2 s (not 50 and 100 ms), so that a stalled loop on a busy machine does not fade
  // or re-anchor before the slave is stopped: the counts below are exact.
  // The slave restarts on its port: one below the ephemeral range, which no other test's port 0
  // can be handed meanwhile.
  Session s(sessionProfile({"fts.tare_samples=0", "fts.bias_N=[0, 0, 8]",
                            "master.max_force_rate_N_per_s=50", "safety.ft_stale_ms=1000",
                            "safety.link_timeout_ms=2000",
                            "net.slave_control_port=" + std::to_string(test::freePort())}));
  REQUIRE(waitFor(
      [&] { return s.master->status().force_N > 1.99 && s.slave.status().commands_received > 100; },
      kWaitS));
  s.slave.stop();
  REQUIRE(waitFor(
      [&] {
        const MasterStatus st = s.master->status();
        return st.force_N == 0.0 && st.link_state == LinkState::kDown && st.reanchors == 1;
      },
      kWaitS));
  // The slave back on the same port (restarted): the FT stream and the commands resume.
  SimSlaveDevices dev2(s.profile);
  SlaveEngine slave2(s.profile, dev2.mirrored, dev2.fts);
  slave2.start();
  REQUIRE(waitFor(
      [&] {
        return s.master->status().link_state == LinkState::kUp &&
               s.master->status().force_N > 1.99 && slave2.status().commands_received > 100;
      },
      kWaitS));
  s.master->stop();
  slave2.stop();
  const auto m = s.master->metrics();
  CHECK(m["ft_stale_fades"] == 1);
  CHECK(m["watchdog"]["ft_stale_fades"] == 1);
  // The new stream is taken whole: as a reset when its indices start below the old one's, or as
  // a continuation when slave2 counted past them before the master's rekey (4 s of silence
  // here) reached it.
  CHECK(m["ft_stream_resets"].get<uint64_t>() <= 1);
  CHECK(m["ft_samples_out_of_order"] == 0);
  CHECK(m["link_state"] == "up");
  // The fade is 10 haptic ticks from the moment the sample went stale (core/test_force_mapping
  // checks the ramp itself); on the real clock a busy machine may delay the ticks.
  const auto& fade = m["watchdog"]["fade_ms"];
  REQUIRE(fade["count"] == 1);
  CHECK(fade["max"].get<double>() <= 10.0 + kTickSlackMs);
  // Outside the fade no tick changed the force by more than the rate limit allows (50 N/s at
  // 1 kHz): the ramp-in after the return included; the limit was what shaped it.
  CHECK(m["safety"]["force_step_max_N"].get<double>() <= 0.05 + 1e-9);
  CHECK(m["safety"]["force_step_max_N"].get<double>() > 0.04);
  CHECK(m["safety"]["force_rate_limited"].get<uint64_t>() >= 70);  // 2 N twice, 0.05 N a tick
  CHECK(m["reanchors"] == 1);
}

TEST_CASE("the e-stop from the master latches on the slave until cleared, without a jump") {
  Session s(sessionProfile());
  REQUIRE(waitFor([&] { return s.slave.status().commands_received > 300; }, kWaitS));
  s.master->requestEStop(true);
  CHECK(s.master->status().estop_requested);
  // Latched by the slave's receive thread, then held by its control loop, then reported.
  REQUIRE(waitFor(
      [&] {
        const SlaveStatus st = s.slave.status();
        const MasterStatus ms = s.master->status();
        return st.estop_engaged && st.last_stop == "estop" && !st.moving && ms.estop_engaged &&
               ms.slave_last_stop == "estop";
      },
      kWaitS));
  // Latched: time passes, the operator keeps moving the stylus, the arm stays put.
  const Pose held = s.slave.status().X_base_hand;
  const uint64_t ft = s.slave.status().ft_samples_sent;
  REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > ft + 500; }, kWaitS));
  CHECK((s.slave.status().X_base_hand.p - held.p).norm() == 0.0);
  CHECK(s.slave.status().estop_engaged);

  s.master->requestEStop(false);
  const uint64_t received = s.slave.status().commands_received;
  REQUIRE(waitFor(
      [&] {
        return !s.slave.status().estop_engaged && !s.master->status().estop_engaged &&
               s.slave.status().commands_received > received + 300;
      },
      kWaitS));
  s.master->stop();
  s.slave.stop();
  const auto sm = s.slave.metrics();
  CHECK(sm["safety"]["estop_engaged"] == false);
  CHECK(sm["safety"]["estop_engagements"] == 1);
  CHECK(sm["safety"]["estop_clears"] == 1);
  const auto m = s.master->metrics();
  CHECK(m["safety"]["estop_requests"] == 2);
  CHECK(m["safety"]["estop_requested"] == false);
  CHECK(m["safety"]["estop_engaged"] == false);
  CHECK(m["rejected"]["total"] == 0);
  CHECK(sm["rejected"]["total"] == 0);
}

TEST_CASE("a latched e-stop refuses every command; only a newer clear releases it") {
  RawSlave r(rawProfile());
  FakeMaster& fm = *r.master;
  const Vec3 target = fm.home.p + Vec3(0.0, 0.03, 0.0);
  const int64_t engage_ns = nowNs();
  fm.send(net::EStopMsg{net::EStopAction::kEngage, 7}, engage_ns);
  // Latched at once (the answer), then held by the control thread (its report).
  REQUIRE(waitFor(
      [&] {
        return fm.poll() && fm.safety.estop_engaged && fm.safety.last_estop_id == 7 &&
               fm.safety.last_stop == net::SafetyStop::kEStop;
      },
      kWaitS));
  // Commands, streamed and reporting: none reaches the arm; reporting ones are told.
  for (int i = 0; i < 50; ++i) fm.command(target, i % 2 ? net::kCommandReportResult : 0);
  REQUIRE(waitFor([&] { return fm.poll() && fm.refusals >= 25; }, kWaitS));
  // A clear older than the engage (delayed in the network) does not release it.
  fm.send(net::EStopMsg{net::EStopAction::kClear, 8}, engage_ns - 1'000'000);
  fm.send(net::EStopMsg{net::EStopAction::kEngage, 9});  // a repeated engage changes nothing
  REQUIRE(waitFor([&] { return fm.poll() && fm.safety.last_estop_id == 9; }, kWaitS));
  CHECK(fm.safety.estop_engaged);
  CHECK(r.slave.status().estop_engaged);
  CHECK((r.slave.status().X_base_hand.p - fm.home.p).norm() < 1e-9);
  // Cleared, the next command is obeyed.
  fm.send(net::EStopMsg{net::EStopAction::kClear, 10});
  REQUIRE(waitFor([&] { return fm.poll() && !fm.safety.estop_engaged; }, kWaitS));
  fm.command(target);
  CHECK(r.reaches(target));
  r.slave.stop();
  const auto m = r.slave.metrics();
  CHECK(m["safety"]["estop_refused"] == 50);
  CHECK(m["safety"]["estop_engagements"] == 1);
  CHECK(m["safety"]["estop_stale_clears"] == 1);
  CHECK(m["safety"]["estop_clears"] == 1);
  CHECK(m["safety"]["refused"] == 50);
  CHECK(m["safety"]["last_stop"] == "estop");
  CHECK(m["arm"]["motions"] == 1);
}

TEST_CASE("commands outside the workspace box are refused; an arm found outside is held") {
  SUBCASE("refused targets") {
    RawSlave r(rawProfile(
        {"safety.workspace_min_m=[0.3, -0.2, 0.05]", "safety.workspace_max_m=[0.6, 0.2, 0.4]"}));
    FakeMaster& fm = *r.master;
    const Vec3 outside = fm.home.p + Vec3(0.0, 0.0, 0.3);  // above the box's top
    fm.command(outside);
    REQUIRE(waitFor([&] { return fm.poll() && fm.refusals >= 1; }, kWaitS));
    fm.command(Vec3(0.44, 0.25, 0.15));  // beside it
    REQUIRE(waitFor([&] { return fm.poll() && fm.refusals >= 2; }, kWaitS));
    CHECK((r.slave.status().X_base_hand.p - fm.home.p).norm() < 1e-9);
    const Vec3 inside = fm.home.p + Vec3(0.02, 0.02, 0.02);
    fm.command(inside);
    CHECK(r.reaches(inside));
    r.slave.stop();
    const auto m = r.slave.metrics();
    CHECK(m["safety"]["workspace_refused"] == 2);
    CHECK(m["safety"]["workspace_stops"] == 0);
    CHECK(m["arm"]["motions"] == 1);
  }
  SUBCASE("held outside, then obeyed back inside") {
    // The home pose (z = 0.15 m) is above this box: found outside at the first tick.
    RawSlave r(rawProfile(
        {"safety.workspace_min_m=[0.3, -0.2, 0.0]", "safety.workspace_max_m=[0.6, 0.2, 0.1]"}));
    FakeMaster& fm = *r.master;
    REQUIRE(waitFor([&] { return r.slave.status().last_stop == "workspace"; }, kWaitS));
    const Vec3 inside(0.44, 0.0, 0.09);
    fm.command(inside);
    CHECK(r.reaches(inside));
    r.slave.stop();
    const auto m = r.slave.metrics();
    CHECK(m["safety"]["workspace_stops"] == 1);  // once per excursion
    CHECK(m["safety"]["workspace_refused"] == 0);
  }
}

TEST_CASE("hand and joint speed limits: motions are planned within them, faster arms are held") {
  struct Case {
    const char* limit;  // the --set that limits
    double value;
    bool hand;     // the hand's limit (else a joint's)
    bool honours;  // the arm plans within the limits (SimArm) or ignores them
  };
  const Case cases[] = {{"safety.max_hand_speed_m_per_s=0.04", 0.04, true, true},
                        {"safety.max_joint_speed_rad_per_s=0.08", 0.08, false, true},
                        {"safety.max_hand_speed_m_per_s=0.02", 0.02, true, false},
                        {"safety.max_joint_speed_rad_per_s=0.04", 0.04, false, false}};
  for (const Case& c : cases) {
    CAPTURE(c.limit);
    CAPTURE(c.honours);
    // The kinematic arm: what is tested is the plan's limits and the supervisor's hold. The arm
    // in physics tracks the plan with an error of its own, which on a slow (sanitizer) build can
    // carry a joint past a limit planned at 0.9 of it: then the supervisor holds it, as it must.
    RawSlave r(rawProfile({c.limit, "arm.model=sim"}), !c.honours);
    FakeMaster& fm = *r.master;
    const Vec3 target = fm.home.p + Vec3(-0.03, 0.03, 0.02);
    fm.command(target);
    if (c.honours) {
      CHECK(r.reaches(target));
    } else {
      REQUIRE(waitFor(
          [&] {
            return fm.poll() && r.slave.status().safety_stops >= 1 && !r.slave.status().moving;
          },
          kWaitS));
    }
    r.slave.stop();
    const auto m = r.slave.metrics()["safety"];
    const double peak = m[c.hand ? "peak_hand_speed_m_per_s" : "peak_joint_speed_rad_per_s"];
    const char* stops = c.hand ? "hand_speed_stops" : "joint_speed_stops";
    if (c.honours) {
      CHECK(m[stops] == 0);
      CHECK(peak <= c.value);
      CHECK(peak > 0.5 * c.value);  // the limit bound the motion
    } else {
      // Held at the first tick over the limit, on the way up: the speed passed it by what the
      // arm gains in one tick (barely, on an idle machine; a late tick on a busy one spans more
      // of the acceleration), well short of the motion's own peak, about 3 times the limit.
      CHECK(m[stops] == 1);
      CHECK(m["last_stop"] == (c.hand ? "hand_speed" : "joint_speed"));
      CHECK(peak > c.value);
      CHECK(peak < 2.0 * c.value);
    }
  }
}

TEST_CASE("a contact force over the threshold holds the arm; pressing further is refused") {
  RawSlave r(rawProfile({"safety.contact_stop_N=20", "safety.workspace_min_m=[-0.3, -0.6, -0.1]"}));
  FakeMaster& fm = *r.master;
  // Down into the table (its top is z = 0, the tool's sphere 1 cm): 3 cm deep would be 90 N.
  const Vec3 home = fm.home.p;
  fm.command(Vec3(home.x(), home.y(), -0.02));
  REQUIRE(waitFor(
      [&] {
        return fm.poll() && r.slave.status().last_stop == "contact" && !r.slave.status().moving;
      },
      kWaitS));
  const Pose held = r.slave.status().X_base_hand;
  CHECK(held.p.z() > 0.0);
  // Deeper: refused; the arm stays (held while moving, the arm in physics comes to rest against
  // the surface within a tenth of a millimetre).
  fm.command(Vec3(home.x(), home.y(), -0.03));
  REQUIRE(waitFor([&] { return fm.poll() && fm.refusals >= 1; }, kWaitS));
  CHECK((r.slave.status().X_base_hand.p - held.p).norm() < 1e-4);
  // Away from the contact: obeyed, and the force eases.
  const Vec3 up(home.x(), home.y(), 0.08);
  fm.command(up);
  CHECK(r.reaches(up));
  CHECK(r.slave.status().force_N < 1.0);
  r.slave.stop();
  const auto m = r.slave.metrics()["safety"];
  CHECK(m["contact_stops"] == 1);
  CHECK(m["contact_refused"] == 1);
  // Held at the first sample over the threshold: the force went past it by what one tick of
  // pressing adds (about 0.2 N at 1 kHz; a late tick on a busy machine adds more), far short of
  // the 90 N its target would press with.
  CHECK(m["peak_force_N"].get<double>() > 20.0);
  CHECK(m["peak_force_N"].get<double>() < 45.0);
}

TEST_CASE("the default limits leave the scripted operator's session alone") {
  Session s(sessionProfile());
  // Several pick-and-place motions, with the presses on the box. Waited for by both: a loaded
  // machine's stalls let the streaming arm come to rest more often, so six motions may complete
  // before the first press; and stall the whole task (a sanitizer build beside other tests took
  // more than twice the usual wait).
  REQUIRE(waitFor(
      [&] {
        return s.master->status().sync.motions_completed >= 6 &&
               s.slave.metrics()["safety"]["peak_force_N"].get<double>() > 5.0;
      },
      4 * kWaitS));
  s.master->stop();
  s.slave.stop();
  const auto m = s.slave.metrics()["safety"];
  // No limit acted (the watchdog and the FT fade depend on the machine's load, not on the
  // limits: a sanitizer build on a busy machine may stall a loop for 50 ms).
  for (const char* k : {"workspace_refused", "workspace_stops", "hand_speed_stops",
                        "joint_speed_stops", "contact_stops", "contact_refused", "estop_refused"}) {
    CAPTURE(k);
    CHECK(m[k] == 0);
  }
  const Profile& p = s.profile;
  MESSAGE("peaks: hand " << m["peak_hand_speed_m_per_s"].get<double>() << " m/s, joint "
                         << m["peak_joint_speed_rad_per_s"].get<double>() << " rad/s, force "
                         << m["peak_force_N"].get<double>() << " N; FT stale fades "
                         << s.master->metrics()["watchdog"]["ft_stale_fades"]);
  CHECK(m["peak_hand_speed_m_per_s"].get<double>() < 0.5 * p.safety.max_hand_speed_m_per_s);
  CHECK(m["peak_joint_speed_rad_per_s"].get<double>() < 0.5 * p.safety.max_joint_speed_rad_per_s);
  CHECK(m["peak_force_N"].get<double>() > 5.0);  // the operator pressed
  CHECK(m["peak_force_N"].get<double>() < 0.75 * p.safety.contact_stop_N);
}

namespace {

// Devices that fault on demand, in front of the simulated ones: what a driver reports when its
// hardware fails (an amplifier trips, a sensor goes silent).
class FaultyArm final : public RobotArm {
 public:
  explicit FaultyArm(RobotArm& inner) : inner_(inner) {}
  CommandResult commandHandPose(const Pose& X, int64_t now_ns) noexcept override {
    return inner_.commandHandPose(X, now_ns);
  }
  DeviceStatus update(int64_t now_ns) noexcept override {
    const DeviceStatus s = inner_.update(now_ns);
    return fault.load() ? DeviceStatus::kHardware : s;
  }
  void hold(int64_t now_ns) noexcept override { inner_.hold(now_ns); }
  [[nodiscard]] const ArmState& state() const noexcept override { return inner_.state(); }
  [[nodiscard]] Pose homePose() const noexcept override { return inner_.homePose(); }
  std::atomic<bool> fault{false};

 private:
  RobotArm& inner_;
};

class FaultyFts final : public ForceTorqueSensor {
 public:
  explicit FaultyFts(ForceTorqueSensor& inner) : inner_(inner) {}
  [[nodiscard]] double rateHz() const noexcept override { return inner_.rateHz(); }
  FtReading sample(int64_t now_ns) noexcept override {
    FtReading r = inner_.sample(now_ns);
    if (fault.load()) r.status = DeviceStatus::kTimeout;
    return r;
  }
  std::atomic<bool> fault{false};

 private:
  ForceTorqueSensor& inner_;
};

class FaultyStylus final : public HapticDevice {
 public:
  explicit FaultyStylus(HapticDevice& inner) : inner_(inner) {}
  HapticSample read(int64_t now_ns) noexcept override {
    HapticSample s = inner_.read(now_ns);
    reads.store(reads.load() + 1);
    if (fault.load()) s.status = DeviceStatus::kDisconnected;
    return s;
  }
  DeviceStatus writeForce(const Vec3& f, int64_t now_ns) noexcept override {
    force_N.store(f.norm());
    return inner_.writeForce(f, now_ns);
  }
  [[nodiscard]] double maxForceN() const noexcept override { return inner_.maxForceN(); }
  std::atomic<bool> fault{false};
  std::atomic<double> force_N{0.0};
  std::atomic<uint64_t> reads{0};

 private:
  HapticDevice& inner_;
};

// A slave whose arm and sensor fault on demand, and the stand-in master.
struct FaultySlave {
  explicit FaultySlave(const Profile& p)
      : dev(p), arm(dev.mirrored), fts(dev.fts), slave(p, arm, fts) {
    slave.start();
    master = std::make_unique<FakeMaster>(slave.controlPort());
    master->send(net::HeartbeatMsg{net::Role::kMaster, 0, Pose{}});
    REQUIRE(waitFor([&] { return master->poll() && slave.status().link_state == LinkState::kUp; },
                    kWaitS));
  }
  SimSlaveDevices dev;
  FaultyArm arm;
  FaultyFts fts;
  SlaveEngine slave;
  std::unique_ptr<FakeMaster> master;
};

}  // namespace

TEST_CASE("a device fault holds the arm, drops commands, and resumes only near the held hand") {
  for (const bool sensor : {false, true}) {
    CAPTURE(sensor);
    FaultySlave r(rawProfile());
    FakeMaster& fm = *r.master;
    const auto status = [&] { return r.slave.status(); };
    // Waits until the faulted device has been called `n` more times (control ticks went by).
    const auto faultsPass = [&](uint64_t n) {
      const uint64_t f0 = status().device_faults;
      REQUIRE(waitFor([&] { return status().device_faults >= f0 + n; }, kWaitS));
    };
    (sensor ? r.fts.fault : r.arm.fault).store(true);
    REQUIRE(waitFor([&] { return fm.poll() && fm.safety.last_stop == net::SafetyStop::kDevice; },
                    kWaitS));
    CHECK(status().last_stop == "device");
    CHECK(fm.safety.resume_guard);
    if (sensor) {
      // No reading of a faulted sensor goes out.
      const uint64_t sent = status().ft_samples_sent;
      faultsPass(50);
      CHECK(status().ft_samples_sent == sent);
    }
    // Commanded while faulted: dropped, the arm stays.
    const Vec3 near = fm.home.p + Vec3(0.003, 0.0, 0.0);
    for (int i = 0; i < 5; ++i) fm.command(near);
    REQUIRE(waitFor([&] { return status().commands_received >= 5; }, kWaitS));
    faultsPass(20);
    CHECK((status().X_base_hand.p - fm.home.p).norm() < 1e-9);
    // Ok again: a target 2 cm away is refused (the resume guard; sent until the slave has seen
    // the device recover), then one 3 mm away is obeyed.
    (sensor ? r.fts.fault : r.arm.fault).store(false);
    REQUIRE(waitFor(
        [&] {
          fm.command(fm.home.p + Vec3(0.02, 0.0, 0.0));
          return fm.poll() && fm.refusals >= 1;
        },
        kWaitS));
    fm.command(near);
    REQUIRE(waitFor(
        [&] {
          fm.poll();
          const SlaveStatus st = status();
          return !st.moving && (st.X_base_hand.p - near).norm() < 1e-3;
        },
        kWaitS));
    const uint64_t sent = status().ft_samples_sent;
    CHECK(waitFor([&] { return status().ft_samples_sent > sent; }, kWaitS));
    r.slave.stop();
    const auto m = r.slave.metrics();
    CHECK(m["safety"]["device_stops"] == 1);
    CHECK(m["safety"]["device_dropped_commands"].get<uint64_t>() >= 5);
    CHECK(m["watchdog"]["resume_refused"].get<uint64_t>() >= 1);
    const auto& d = m["devices"][sensor ? "fts" : "arm"];
    CHECK(d["runs"] == 1);
    CHECK(d["faults"].get<uint64_t>() >= 20);
    CHECK(d["last"] == (sensor ? "timeout" : "hardware"));
    CHECK(m["devices"][sensor ? "arm" : "fts"]["faults"] == 0);
  }
}

TEST_CASE("a haptic device fault fades the force out and stops commands; it resumes after") {
  // The untared 8 N bias gives a steady 2 N on the hand (as in the FT fade test above).
  const Profile p = sessionProfile({"fts.tare_samples=0", "fts.bias_N=[0, 0, 8]",
                                    "safety.link_timeout_ms=2000", "safety.ft_stale_ms=1000"});
  SimSlaveDevices slave_dev(p);
  SlaveEngine slave(p, slave_dev.mirrored, slave_dev.fts);
  slave.start();
  Profile mp = p;
  mp.net.slave_control_port = slave.controlPort();
  SimMasterDevices master_dev(mp);
  FaultyStylus stylus(master_dev.op);
  MasterEngine master(mp, stylus);
  master.start();
  REQUIRE(waitFor(
      [&] { return stylus.force_N.load() > 1.99 && slave.status().commands_received > 100; },
      kWaitS));
  stylus.fault.store(true);
  REQUIRE(waitFor([&] { return stylus.force_N.load() == 0.0; }, kWaitS));
  // The fade took 10 ticks from the fault: nothing is in flight. 200 ticks later, still nothing
  // has been sent.
  const uint64_t received = slave.status().commands_received;
  const uint64_t reads = stylus.reads.load();
  REQUIRE(waitFor([&] { return stylus.reads.load() >= reads + 200; }, kWaitS));
  CHECK(slave.status().commands_received == received);
  CHECK(stylus.force_N.load() == 0.0);
  stylus.fault.store(false);
  REQUIRE(waitFor(
      [&] {
        return stylus.force_N.load() > 1.99 && slave.status().commands_received > received + 100;
      },
      kWaitS));
  master.stop();
  slave.stop();
  const auto m = master.metrics();
  CHECK(m["device"]["read"]["runs"] == 1);
  CHECK(m["device"]["read"]["faults"].get<uint64_t>() >= 200);
  CHECK(m["device"]["read"]["last"] == "disconnected");
  CHECK(m["device"]["write"]["faults"] == 0);
}
