#include <doctest/doctest.h>

#include <atomic>
#include <bit>
#include <cmath>
#include <random>
#include <thread>

#include "rt_guard.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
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

// Deadlines of the waits below only bound a hung test: the sanitizer builds run these on a busy
// 2-core machine, where the loops may run several times slower than on an idle one.
constexpr double kWaitS = 60.0;
// Direct loopback: the FT delay is normally well under a millisecond; this bound survives a
// sanitizer build on a busy machine and still tells a corrected clock from one 250 ms off.
constexpr double kLoopbackDelayMaxMs = 50.0;

Profile directProfile(std::vector<std::string> extra = {}) {
  std::vector<std::string> sets = {"link.enabled=false", "net.slave_control_port=0",
                                   "net.slave_video_port=0", "realtime.lock_memory=false",
                                   "security.key_dir=" + test::keyDir()};
  sets.insert(sets.end(), extra.begin(), extra.end());
  return loadProfile("default", sets);
}

// Master and slave in this process, joined directly over loopback.
// With `display`, the master's render stage hands its frames to the display feed (as for the
// operator window) instead of composing them.
struct Session {
  explicit Session(const Profile& p, bool display = false)
      : profile(p), slave_dev(p), slave(p, slave_dev.mirrored, slave_dev.fts, &slave_dev.camera) {
    slave.start();
    profile.net.slave_control_port = slave.controlPort();
    profile.net.slave_video_port = slave.videoPort();
    master_dev = std::make_unique<SimMasterDevices>(profile);
    master = std::make_unique<MasterEngine>(profile, master_dev->op);
    master_dev->op.watch(&master->operatorView());
    if (display) master->enableDisplay();
    master->start();
  }
  void stop() {
    master->stop();
    slave.stop();
  }
  Profile profile;
  SimSlaveDevices slave_dev;
  SlaveEngine slave;
  std::unique_ptr<SimMasterDevices> master_dev;
  std::unique_ptr<MasterEngine> master;
};

}  // namespace

TEST_CASE("metrics() and status() may be read from another thread while both engines run") {
  // Under ThreadSanitizer this proves what metrics() reads is published, not shared: the force
  // path, the link, the VR sync, the video stages and the slave's control loop all write while
  // this thread reads them.
  for (const char* mode : {"multi", "single"}) {
    CAPTURE(mode);
    Session s(directProfile({std::string("threading.mode=") + mode, "video.width=320",
                             "video.height=240", "video.fps=20"}));
    uint64_t last_ft = 0, last_commands = 0;
    int reads = 0;
    const bool flowing = waitFor(
        [&] {
          const auto m = s.master->metrics();
          const auto sm = s.slave.metrics();
          (void)s.master->status();
          (void)s.slave.status();
          ++reads;
          const auto ft = m["ft_samples_received"].get<uint64_t>();
          const auto commands = sm["commands_received"].get<uint64_t>();
          CHECK(ft >= last_ft);  // counts only grow
          CHECK(commands >= last_commands);
          last_ft = ft;
          last_commands = commands;
          return ft > 1000 && m["frames_decoded"].get<uint64_t>() > 5 &&
                 m["sync"]["motions"].is_array() && sm["control_ticks"].get<uint64_t>() > 1000;
        },
        kWaitS);
    s.stop();
    CHECK(flowing);
    CHECK(reads > 1);
  }
}

TEST_CASE("the force path runs end to end between the engines") {
  Session s(directProfile());
  // Waits for the FT stream, not for time: 1500 rendered samples.
  REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > 1500; }, kWaitS));
  s.stop();
  const auto m = s.master->metrics();
  const auto sm = s.slave.metrics();
  // Received, none lost (the last ones may still have been in the master's socket when it
  // stopped, however many a busy machine left there).
  CHECK(m["ft_samples_received"].get<uint64_t>() > 0);
  CHECK(m["ft_samples_received"].get<uint64_t>() <= sm["ft_samples_sent"].get<uint64_t>());
  CHECK(m["ft_samples_lost"] == 0);
  // Delays are recorded once the clocks are synchronised (how many samples came before that is
  // the machine's speed), of samples received.
  CHECK(m["ft_delay_ms"]["count"].get<uint64_t>() > 0);
  CHECK(m["ft_delay_ms"]["count"].get<uint64_t>() <= m["ft_samples_received"].get<uint64_t>());
  CHECK(m["link"]["clock_synced"] == true);
  // Commands flowed the other way (the haptic loop's rate on a busy machine is not asserted).
  CHECK(m["commands_sent"].get<uint64_t>() > 0);
  CHECK(sm["commands_received"].get<uint64_t>() > 0);
  CHECK(sm["commands_received"].get<uint64_t>() <= m["commands_sent"].get<uint64_t>());
  CHECK(sm["commands_applied"].get<uint64_t>() > 0);
  CHECK(m["rejected"]["total"] == 0);
  CHECK(sm["rejected"]["total"] == 0);
  CHECK(sm["tare"]["samples"] == 200);
}

TEST_CASE("clock sync corrects a slave clock that is far off") {
  Session s(directProfile({"slave.clock_offset_ms=250"}));
  REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > 2000; }, kWaitS));
  s.stop();
  const auto m = s.master->metrics();
  // The estimate's error is half the difference of the two legs' delays, well under a
  // millisecond on an idle machine; 10 ms leaves room for a busy one.
  CHECK(std::abs(m["link"]["clock_offset_ms"].get<double>() - 250.0) < 10.0);
  // Without correction every delay would read about -250 ms (counted as underflow at 0) or
  // +250 ms; corrected, loopback delays stay far below that.
  CHECK(m["ft_delay_ms"]["p50"].get<double>() < kLoopbackDelayMaxMs);
  CHECK(m["ft_delay_ms"]["p50"].get<double>() > 0.0);
}

TEST_CASE("the haptic, control and render loops neither allocate, lock, wait nor write") {
  if (!test::rtGuardActive()) {
    MESSAGE("skipped: " << test::rtGuardStatus());
    return;
  }
  // In single mode only the servo steps are real-time sections; the guard checks them too. Each
  // sync mode runs its own path through the haptic gate and the render stage's display.
  // With a display (the operator window's path) the render stage publishes each frame to it; a
  // thread stands in for the window and takes them.
  // The MuJoCo arm in servo mode (physics on the control loop, setpoints every tick) in both
  // modes too, with direct feedback, with passivity control on both ports and with the local
  // model (the slave's estimator, the master's rendering); the operator's hand model runs in
  // every configuration.
  struct Config {
    const char* mode;
    const char* sync;
    bool display;
    bool physics;
    const char* architecture;
  };
  const Config configs[] = {{"multi", "predictive", false, false, "direct"},
                            {"single", "predictive", false, false, "direct"},
                            {"multi", "blocking", false, false, "direct"},
                            {"multi", "off", false, false, "direct"},
                            {"multi", "predictive", true, false, "direct"},
                            {"single", "predictive", true, false, "direct"},
                            {"multi", "off", false, true, "direct"},
                            {"single", "off", false, true, "direct"},
                            {"multi", "off", false, true, "tdpa"},
                            {"single", "predictive", false, true, "tdpa"},
                            {"multi", "predictive", false, true, "local_model"},
                            {"single", "off", false, true, "local_model"}};
  for (const auto& [mode, sync, display, physics, architecture] : configs) {
    CAPTURE(mode);
    CAPTURE(sync);
    CAPTURE(display);
    CAPTURE(physics);
    CAPTURE(architecture);
    const std::string arch = architecture;
    test::rtGuardReset();
    std::vector<std::string> sets = {"log.level=off",
                                     std::string("threading.mode=") + mode,
                                     std::string("slave.threading.mode=") + mode,
                                     "video.fps=15",
                                     "video.width=640",
                                     "video.height=480",
                                     std::string("sync.mode=") + sync};
    if (physics) {
      sets.insert(sets.end(), {"arm.model=mujoco", "slave.mode=servo", "sync.deadband_mm=0"});
    }
    sets.push_back("control.architecture=" + arch);
    Session s(directProfile(sets), display);
    std::atomic<bool> window_open{display};
    std::thread window([&] {
      while (window_open.load()) {
        (void)s.master->display().video()->take();
        std::this_thread::sleep_for(std::chrono::milliseconds(16));
      }
    });
    REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > 2000; }, kWaitS));
    REQUIRE(waitFor([&] { return s.master->status().frames_decoded > 10; }, kWaitS));
    if (std::string(sync) == "blocking") {
      REQUIRE(waitFor([&] { return s.master->status().sync.motions_completed >= 2; }, kWaitS));
    }
    const test::RtGuardCounts c = test::rtGuardCounts();
    window_open.store(false);
    window.join();
    s.stop();
    CHECK(c.alloc == 0);
    CHECK(c.dealloc == 0);
    CHECK(c.lock == 0);
    CHECK(c.wait == 0);
    CHECK(c.io == 0);
    // The guard saw the loops run: ticks inside real-time sections, and frames composed by the
    // render stage (how many in the time the waits took is the machine's speed).
    const auto m = s.master->metrics();
    CHECK(m["haptic_ticks"].get<uint64_t>() > 100);
    CHECK(m["frames_composed"].get<uint64_t>() > 0);
    if (display) CHECK(m["video"]["display"]["taken"].get<uint64_t>() > 0);
    // Passivity control ran on both sides: each heard the other's energies.
    if (arch != "direct") {
      CHECK(m["tdpa"]["energy_msgs"]["accepted"].get<uint64_t>() > 100);
      CHECK(s.slave.metrics()["tdpa"]["energy_msgs"]["accepted"].get<uint64_t>() > 100);
    }
    // The local model heard the slave's estimates.
    if (arch == "local_model") {
      CHECK(m["local_model"]["estimates"]["accepted"].get<uint64_t>() > 10);
      CHECK(s.slave.metrics()["local_model"]["updates_sent"].get<uint64_t>() > 10);
    }
  }
}

TEST_CASE("with a display the render stage hands over frames, and the feed carries the state") {
  Session s(directProfile({"video.fps=20", "video.width=320", "video.height=240"}), true);
  CHECK_THROWS_AS(s.master->enableDisplay(), Error);  // only before start()
  DisplayFeed& feed = s.master->display();
  REQUIRE(feed.video() != nullptr);
  uint64_t taken = 0;
  uint64_t last_seq = 0;
  bool in_order = true;
  REQUIRE(waitFor(
      [&] {
        if (const video::RgbFrame* f = feed.video()->take()) {
          CHECK(f->width() == 320);
          CHECK(f->height() == 240);
          in_order = in_order && f->sequence() > last_seq;
          last_seq = f->sequence();
          ++taken;
        }
        return taken >= 10;
      },
      kWaitS));
  CHECK(in_order);
  // The VR arm's displayed hand, the commanded target, the real arm and the haptic loop.
  Pose shown;
  Pose target;
  net::ArmStateMsg arm;
  HapticLive live;
  CHECK(feed.shown_hand.read(shown));
  CHECK(feed.hand_target.read(target));
  CHECK(feed.arm_state.read(arm));
  CHECK(arm.q.allFinite());
  CHECK(feed.haptic.read(live));
  CHECK(live.samples > 0);
  CHECK(live.ft_delay_valid);
  CHECK(live.ft_delay_ms > 0.0);
  // One sample's delay, direct loopback: a stalled loop on a busy machine may hold it for a
  // while, but not for seconds.
  CHECK(live.ft_delay_ms < 1000.0);
  CHECK((shown.p - arm.X_base_hand.p).norm() < 0.05);  // the display follows the real arm
  s.stop();
  const auto v = s.master->metrics()["video"];
  CHECK(v["display"]["enabled"] == true);
  CHECK(v["display"]["taken"] == taken);
  // Every frame published was taken or superseded, but for one the render stage may have
  // published after the last take; superseded ones count as dropped.
  const uint64_t published = v["display"]["published"].get<uint64_t>();
  const uint64_t accounted =
      v["display"]["taken"].get<uint64_t>() + v["display"]["superseded"].get<uint64_t>();
  CHECK(published >= accounted);
  CHECK(published <= accounted + 1);
  CHECK(v["dropped"]["superseded_before_display"] == v["display"]["superseded"]);
  CHECK(v["frames_composed"] == v["display"]["published"]);
}

TEST_CASE("each threading mode delivers the force and the video") {
  for (const char* mode : {"single", "multi"}) {
    CAPTURE(mode);
    Session s(directProfile({std::string("threading.mode=") + mode,
                             std::string("slave.threading.mode=") + mode, "video.width=320",
                             "video.height=240", "video.fps=10", "video.quality=80"}));
    // Small frames: under TSan a single-mode slave renders them in its control tick.
    REQUIRE(waitFor([&] { return s.master->status().frames_decoded >= 20; }, kWaitS));
    REQUIRE(waitFor([&] { return s.slave.status().ft_samples_sent > 1500; }, kWaitS));
    s.stop();
    const auto m = s.master->metrics();
    const auto sm = s.slave.metrics();
    CHECK(m["threading"]["mode"] == mode);
    CHECK(sm["threading"]["mode"] == mode);
    CHECK(m["ft_samples_received"].get<uint64_t>() > 0);
    CHECK(m["ft_samples_received"].get<uint64_t>() <= sm["ft_samples_sent"].get<uint64_t>());
    CHECK(m["ft_samples_lost"] == 0);
    CHECK(m["ft_delay_ms"]["p50"].get<double>() < kLoopbackDelayMaxMs);  // direct loopback
    CHECK(m["frames_decoded"].get<uint64_t>() >= 20);
    // Latencies are recorded once the clocks are synchronised, of decoded frames.
    CHECK(m["video_latency_ms"]["count"].get<uint64_t>() > 0);
    CHECK(m["video_latency_ms"]["count"].get<uint64_t>() <= m["frames_decoded"].get<uint64_t>());
    CHECK(m["video_latency_ms"]["p50"].get<double>() > 0.0);
    CHECK(m["decode_ms"]["count"].get<uint64_t>() >= 20);
    // Loopback loses nothing: every frame sent is decoded, but the last in flight. "Sent" as the
    // master last heard it from the slave: the slave goes on sending to the master until it is
    // stopped itself, for however long the master's stop takes.
    REQUIRE(m.contains("camera"));
    CHECK(m["frames_decoded"].get<uint64_t>() + 3 >= m["camera"]["frames_sent"].get<uint64_t>());
    CHECK(m["camera"]["frames_sent"].get<uint64_t>() <= sm["frames_sent"].get<uint64_t>());
    CHECK(m["video"]["width"] == 320);
    const double c = m["compression_rate"].get<double>();
    CHECK(c > 0.5);
    CHECK(c < 1.0);
    CHECK(m["master_cpu_percent"].get<double>() > 0.0);
  }
}

TEST_CASE("camera controls reach the slave's camera and come back as its state") {
  Session s(directProfile(
      {"video.width=640", "video.height=480", "video.fps=10", "video.follow_hand=false"}));
  REQUIRE(waitFor([&] { return s.master->status().camera_valid; }, kWaitS));
  const net::CameraStateMsg before = s.master->status().camera;
  CHECK_FALSE(before.follow_hand);

  net::CameraControlMsg zoom;
  zoom.op = net::CameraOp::kZoomSteps;
  zoom.zoom_steps = 3;
  const uint32_t id = s.master->sendCameraControl(zoom);
  REQUIRE(id != 0);
  REQUIRE(waitFor([&] { return s.master->status().camera.last_control_id == id; }, kWaitS));
  CHECK(s.master->status().camera.hfov_rad < before.hfov_rad * 0.8);

  net::CameraControlMsg look;
  look.op = net::CameraOp::kSetPanTilt;
  look.pan_rad = 0.2;
  look.tilt_rad = -0.1;
  const uint32_t id2 = s.master->sendCameraControl(look);
  REQUIRE(waitFor([&] { return s.master->status().camera.last_control_id == id2; }, kWaitS));
  CHECK(s.master->status().camera.pan_rad == doctest::Approx(0.2));
  CHECK(s.master->status().camera.tilt_rad == doctest::Approx(-0.1));

  net::CameraControlMsg follow;
  follow.op = net::CameraOp::kFollowHand;
  follow.on = true;
  const uint32_t id3 = s.master->sendCameraControl(follow);
  REQUIRE(waitFor([&] { return s.master->status().camera.last_control_id == id3; }, kWaitS));
  CHECK(s.master->status().camera.follow_hand);
  s.stop();
  CHECK(s.slave.metrics()["video"]["controls_applied"].get<uint64_t>() == 3);
}

// Secure, the thief's plain hellos do not authenticate; insecure, the host check refuses them.
static void videoThief(bool insecure) {
  CAPTURE(insecure);
  Session s(directProfile({"video.width=320", "video.height=240", "video.fps=10",
                           "security.insecure=" + std::string(insecure ? "true" : "false")}));
  REQUIRE(waitFor([&] { return s.master->status().frames_decoded >= 3; }, kWaitS));
  // Another host (127.0.0.2, loopback too) asks for the stream with master hellos.
  asio::io_context io;
  net::UdpChannel thief(io, "127.0.0.2", 0, "thief");
  const auto to = net::resolvePeer("127.0.0.1", s.slave.videoPort(), "slave video");
  std::array<uint8_t, net::kMaxDatagram> buf{};
  const net::HeartbeatMsg hello{net::Role::kMaster, 0, Pose{}};
  int received = 0;
  thief.startReceiving(
      [&](std::span<const uint8_t>, const net::PeerAddress&, int64_t) { ++received; });
  for (uint32_t i = 1; i <= 50; ++i) {
    const size_t n = net::encode(net::Header{net::MsgType::kHeartbeat, i, nowNs()}, hello, buf);
    REQUIRE(thief.sendTo({buf.data(), n}, to));
  }
  const uint64_t frames = s.master->status().frames_decoded;
  REQUIRE(waitFor([&] { return s.master->status().frames_decoded >= frames + 5; }, kWaitS));
  io.poll();
  s.stop();
  CHECK(received == 0);
  const auto sm = s.slave.metrics();
  if (insecure) {
    CHECK(sm["video"]["rejected_unexpected"].get<uint64_t>() >= 50);
  } else {
    CHECK(sm["security"]["video"]["auth_rejected"].get<uint64_t>() >= 50);
  }
  CHECK(sm["video"]["master_changes"] == 1);
}

TEST_CASE("video goes only to the control channel's master host") {
  SUBCASE("insecure") {
    videoThief(true);
  }
  SUBCASE("secure") {
    videoThief(false);
  }
}

// Insecure, the decoder and the peer checks are all there is; secure, nothing unauthentic even
// reaches the decoder.
static void hostileDatagrams(bool insecure) {
  CAPTURE(insecure);
  Profile p = directProfile({"security.insecure=" + std::string(insecure ? "true" : "false")});
  SimSlaveDevices dev(p);
  SlaveEngine slave(p, dev.mirrored, dev.fts, &dev.camera);
  slave.start();
  asio::io_context io;
  net::UdpChannel attacker(io, "127.0.0.1", 0, "attacker");
  const auto to = net::resolvePeer("127.0.0.1", slave.controlPort(), "slave");

  // A valid command as the seed, then garbage, truncations, corrupted headers and commands with
  // poisoned values.
  std::array<uint8_t, net::kMaxDatagram> buf{};
  net::CommandMsg cmd;
  cmd.X_base_hand.p = Vec3(0.4, 0.1, 0.1);
  const size_t n = net::encode(net::Header{net::MsgType::kCommand, 1, nowNs()}, cmd, buf);
  std::mt19937_64 rng(99);
  // The hand as the slave reports it (the control thread steps the arm in physics all the while;
  // the mirror's view has one reader, the camera).
  const Vec3 p_before = slave.status().X_base_hand.p;
  int sent = 0;
  for (int i = 0; i < 5000; ++i) {
    std::vector<uint8_t> d(buf.begin(), buf.begin() + static_cast<long>(n));
    switch (i % 5) {
      case 0: d.assign(rng() % 2000, static_cast<uint8_t>(rng())); break;  // foreign
      case 1: d.resize(rng() % n); break;                                  // truncated
      case 2: d[rng() % 8] ^= 0xFF; break;                                 // corrupted header
      case 3: std::fill(d.begin() + 24, d.begin() + 32, 0xFF); break;      // NaN position
      default: {                                                           // 100 m away
        const uint64_t bits = std::bit_cast<uint64_t>(100.0);
        for (int k = 0; k < 8; ++k)
          d[24 + static_cast<size_t>(k)] = static_cast<uint8_t>(bits >> (8 * k));
        break;
      }
    }
    if (d.empty()) d.push_back(0);
    if (d == std::vector<uint8_t>(buf.begin(), buf.begin() + static_cast<long>(n))) continue;
    attacker.sendTo(d, to);
    ++sent;
    // Every 200, until the slave has counted all so far: its socket buffer never overflows,
    // however slowly a sanitizer build on a busy machine drains it.
    if (i % 200 == 0) {
      REQUIRE(waitFor(
          [&] {
            const SlaveStatus st = slave.status();
            return st.rejected + st.auth_rejected >= static_cast<uint64_t>(sent);
          },
          kWaitS));
    }
  }
  REQUIRE(waitFor(
      [&] {
        const SlaveStatus st = slave.status();
        return st.rejected + st.auth_rejected >= static_cast<uint64_t>(sent);
      },
      kWaitS));
  slave.stop();
  const auto m = slave.metrics();
  CHECK(m["commands_received"] == 0);
  CHECK(m["arm"]["motions"] == 0);
  CHECK((slave.status().X_base_hand.p - p_before).norm() < 1e-6);
  if (!insecure) {
    CHECK(m["auth_rejected"] == sent);
    CHECK(m["rejected"]["total"] == 0);
    return;
  }
  CHECK(m["rejected"]["total"] == sent);
  CHECK(m["rejected"]["bad_magic"].get<int>() > 0);
  CHECK(m["rejected"]["truncated"].get<int>() > 0);
  CHECK(m["rejected"]["non_finite"].get<int>() > 0);
  CHECK(m["rejected"]["out_of_range"].get<int>() > 0);
}

TEST_CASE("hostile datagrams are counted and never move the arm") {
  SUBCASE("insecure") {
    hostileDatagrams(true);
  }
  SUBCASE("secure") {
    hostileDatagrams(false);
  }
}

static void secondSender(bool insecure) {
  CAPTURE(insecure);
  Session s(directProfile({"security.insecure=" + std::string(insecure ? "true" : "false")}));
  REQUIRE(waitFor([&] { return s.slave.status().commands_received > 500; }, kWaitS));
  asio::io_context io;
  net::UdpChannel intruder(io, "127.0.0.1", 0, "intruder");
  const auto to = net::resolvePeer("127.0.0.1", s.slave.controlPort(), "slave");
  std::array<uint8_t, net::kMaxDatagram> buf{};
  net::CommandMsg cmd;
  cmd.X_base_hand.p = Vec3(0.3, 0.3, 0.3);  // reachable, far from where the operator is
  for (int i = 0; i < 500; ++i) {
    const size_t n = net::encode(net::Header{net::MsgType::kCommand, 1, nowNs()}, cmd, buf);
    intruder.sendTo({buf.data(), n}, to);
  }
  REQUIRE(waitFor(
      [&] {
        const SlaveStatus st = s.slave.status();
        return st.rejected + st.auth_rejected >= 500;
      },
      kWaitS));
  s.stop();
  const auto sm = s.slave.metrics();
  // Secure, its plain commands do not authenticate; insecure, the pinned master refuses them.
  CHECK(sm[insecure ? "rejected" : "security"][insecure ? "unexpected_peer" : "auth_rejected"] ==
        500);
  CHECK(sm["link"]["master_changes"] == 1);
  // The arm followed the operator only: it is nowhere near the intruder's target.
  CHECK((s.slave_dev.arm.state().X_base_hand.p - cmd.X_base_hand.p).norm() > 0.1);
}

TEST_CASE("a second sender cannot steer the arm while the master is alive") {
  SUBCASE("insecure") {
    secondSender(true);
  }
  SUBCASE("secure") {
    secondSender(false);
  }
}

TEST_CASE("when the slave goes silent the force fades out and the mapping re-anchors") {
  // A sensor bias the slave does not tare away gives a steady force to fade. The FT stream is
  // stale after 1 s and the link down after 2 s rather than the default 50 and 100 ms, so that a
  // loop stalled on a busy machine does not fade or re-anchor before the slave is stopped (the
  // counts below are exact).
  Session s(directProfile({"fts.tare_samples=0", "fts.bias_N=[0, 0, 8]", "safety.ft_stale_ms=1000",
                           "safety.link_timeout_ms=2000"}));
  // Commands flowing means the mapping has anchored to the slave's reported pose.
  REQUIRE(waitFor(
      [&] { return s.master->status().force_N > 1.0 && s.slave.status().commands_received > 100; },
      kWaitS));
  s.slave.stop();
  // The slave's threads stop one after another (slowly under TSan), so the FT stream can go
  // stale while other messages still keep the link up: wait for all three outcomes.
  REQUIRE(waitFor(
      [&] {
        const MasterStatus st = s.master->status();
        return st.force_N == 0.0 && st.link_state == LinkState::kDown && st.reanchors == 1;
      },
      kWaitS));
  s.master->stop();
  const auto m = s.master->metrics();
  CHECK(m["ft_stale_fades"] == 1);
  CHECK(m["reanchors"] == 1);
}

namespace {

// An integrator's loop: ticks `tick` every `period_ns` on absolute deadlines until stopped, as
// a ros2_control update() or a haptic SDK's scheduler would.
class HostLoop {
 public:
  template <typename F>
  HostLoop(int64_t period_ns, F tick)
      : thread_([this, period_ns, tick] {
          int64_t next = nowNs();
          while (run_.load()) {
            tick(nowNs());
            next += period_ns;
            std::this_thread::sleep_for(
                std::chrono::nanoseconds(std::max<int64_t>(0, next - nowNs())));
          }
        }) {}
  ~HostLoop() { stop(); }
  void stop() {
    run_.store(false);
    if (thread_.joinable()) thread_.join();
  }

 private:
  std::atomic<bool> run_{true};
  std::thread thread_;
};

}  // namespace

TEST_CASE("host-driven engines: the integrator's loops tick both; the cycles stay real-time") {
  // Multi: only the cycles move to the host's threads. Single: the whole single-thread tick
  // (receive, cycle, decode or camera) runs there, and tele has no thread of its own but the
  // log drain.
  for (const char* mode : {"multi", "single"}) {
    CAPTURE(mode);
    test::rtGuardReset();
    const Profile p = directProfile({"log.level=off", std::string("threading.mode=") + mode,
                                     std::string("slave.threading.mode=") + mode, "video.fps=15",
                                     "video.width=640", "video.height=480"});
    SimSlaveDevices slave_dev(p);
    SlaveEngine slave(p, slave_dev.mirrored, slave_dev.fts, &slave_dev.camera);
    slave.start(Drive::kHost);
    Profile mp = p;
    mp.net.slave_control_port = slave.controlPort();
    mp.net.slave_video_port = slave.videoPort();
    SimMasterDevices master_dev(mp);
    MasterEngine master(mp, master_dev.op);
    master_dev.op.watch(&master.operatorView());
    master.start(Drive::kHost);
    HostLoop slave_loop(1'000'000, [&](int64_t now) { slave.tick(now); });
    HostLoop master_loop(1'000'000, [&](int64_t now) { (void)master.tick(now); });
    REQUIRE(waitFor([&] { return slave.status().ft_samples_sent > 2000; }, kWaitS));
    REQUIRE(waitFor([&] { return master.status().frames_decoded > 10; }, kWaitS));
    REQUIRE(waitFor([&] { return slave.status().commands_received > 500; }, kWaitS));
    const test::RtGuardCounts c = test::rtGuardCounts();
    master_loop.stop();
    slave_loop.stop();
    master.stop();
    slave.stop();
    if (test::rtGuardActive()) {
      CHECK(c.alloc == 0);
      CHECK(c.dealloc == 0);
      CHECK(c.lock == 0);
      CHECK(c.wait == 0);
      CHECK(c.io == 0);
    }
    const auto m = master.metrics();
    const auto sm = slave.metrics();
    CHECK(m["threading"]["drive"] == "host");
    CHECK(sm["threading"]["drive"] == "host");
    CHECK(m["haptic_ticks"].get<uint64_t>() > 1000);
    CHECK(sm["control_ticks"].get<uint64_t>() > 1000);
    CHECK_FALSE(m.contains("haptic_wake_latency_us"));  // no haptic thread of tele's
    CHECK(m["ft_samples_lost"] == 0);
    CHECK(m["ft_delay_ms"]["count"].get<uint64_t>() > 0);
    CHECK(sm["commands_applied"].get<uint64_t>() > 0);
  }
}
