#include <doctest/doctest.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <string>

#include "tele/config/profile.hpp"
#include "tele/core/error.hpp"
#include "tele/threads/realtime.hpp"

using namespace tele;

namespace {

// The error message of loading `text` with `sets`, or "" when it loads.
std::string errorOf(const std::string& text, const std::vector<std::string>& sets = {}) {
  try {
    parseProfile(text, "test.toml", sets);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

TEST_CASE("the built-in profiles are there and load") {
  const auto names = builtinProfileNames();
  for (const char* n : {"default", "lan", "paper-jgn-2001"}) {
    CHECK(std::find(names.begin(), names.end(), n) != names.end());
    const Profile p = loadProfile(n);
    CHECK(p.profile.name == n);
    CHECK(p.profile.source == std::string("embedded:") + n);
  }
}

TEST_CASE("the default profile states exactly the engine defaults") {
  // Every key in default.toml equals the built-in default, so a profile that omits a key gets
  // what default.toml documents.
  CHECK(dumpProfile(loadProfile("default")) == dumpProfile(Profile{}));
  const Profile p = loadProfile("default");
  CHECK(p.link.to_slave.delay_ms == 5.0);
  CHECK(p.link.to_master.delay_ms == 5.0);
  CHECK(p.link.to_slave.jitter_ms == 0.5);
  CHECK(p.master.max_force_N == 3.3);
  CHECK(p.fts.rate_hz == 1000.0);
}

TEST_CASE("link keys set both directions; per-direction tables override one") {
  const Profile p = parseProfile(R"(
[link]
delay_ms = 10
loss = 0.1
[link.to_master]
delay_ms = 30
)",
                                 "t.toml");
  CHECK(p.link.to_slave.delay_ms == 10.0);
  CHECK(p.link.to_master.delay_ms == 30.0);
  CHECK(p.link.to_master.loss == 0.1);
}

TEST_CASE("--set overrides apply in order and are typed by the schema") {
  const Profile p = loadProfile(
      "default", {"link.delay_ms=20", "link.jitter_ms=0", "link.loss=0.25",
                  "link.bandwidth_mbps=12.5", "log.level=debug", "master.phase_align=false",
                  "threading.cpus=\"0-1\"", "fts.bias_N=[0.1, 0.2, 0.3]", "link.delay_ms=21"});
  CHECK(p.link.to_slave.delay_ms == 21.0);
  CHECK(p.link.to_master.delay_ms == 21.0);
  CHECK(p.link.to_slave.jitter_ms == 0.0);
  CHECK(p.link.to_master.loss == 0.25);
  CHECK(p.link.to_slave.bandwidth_mbps == 12.5);
  CHECK(p.log.level == "debug");
  CHECK_FALSE(p.master.phase_align);
  CHECK(p.threading.cpus == std::vector<int>{0, 1});
  CHECK(loadProfile("default", {"threading.cpus=1"}).threading.cpus == std::vector<int>{1});
  CHECK(loadProfile("default", {"net.slave_host=localhost"}).net.slave_host == "localhost");
  CHECK(loadProfile("default", {"profile.description=10"}).profile.description == "10");
  CHECK(p.fts.bias_N[2] == 0.3);
}

TEST_CASE("each kind of configuration error names the key and the file") {
  SUBCASE("unknown key") {
    const auto e = errorOf("[link]\ndelay = 5\n");
    CHECK(contains(e, "test.toml"));
    CHECK(contains(e, "unknown key 'link.delay'"));
    CHECK(contains(errorOf("[nosuch]\nx = 1\n"), "unknown key 'nosuch.x'"));
  }
  SUBCASE("wrong type") {
    CHECK(
        contains(errorOf("[link]\ndelay_ms = \"five\"\n"), "key 'link.delay_ms' must be a number"));
    CHECK(contains(errorOf("[link]\nenabled = 1\n"), "key 'link.enabled' must be true or false"));
    CHECK(contains(errorOf("[net]\nslave_control_port = 1.5\n"), "must be an integer"));
    CHECK(contains(errorOf("[fts]\nbias_N = [1, 2]\n"), "array of three numbers"));
  }
  SUBCASE("out of range") {
    const auto e = errorOf("[link]\nloss = 1.5\n");
    CHECK(contains(e, "test.toml: key 'link.loss' = 1.5 is out of range [0.0, 1.0]"));
    CHECK(contains(errorOf("[link]\ndelay_ms = -1\n"), "'link.delay_ms'"));
    CHECK(contains(errorOf("[net]\nslave_control_port = 70000\n"), "out of range"));
    CHECK(contains(errorOf("[master]\nmax_force_N = nan\n"), "out of range"));
  }
  SUBCASE("not one of the choices") {
    CHECK(contains(errorOf("[log]\nlevel = \"loud\"\n"), "is not one of"));
  }
  SUBCASE("bad CPU list") {
    CHECK(contains(errorOf("[threading]\ncpus = \"zero\"\n"), "threading.cpus"));
  }
  SUBCASE("TOML syntax error gives file, line and column") {
    CHECK(contains(errorOf("[link]\ndelay_ms = = 5\n"), "test.toml:2:"));
  }
  SUBCASE("cross-key check") {
    CHECK(contains(errorOf("[fts]\nrate_hz = 300\n"), "'fts.rate_hz'"));
  }
  SUBCASE("--set errors name the override") {
    const auto e = errorOf("", {"link.loss=2"});
    CHECK(contains(e, "--set link.loss=2"));
    CHECK(contains(e, "out of range"));
    CHECK(contains(errorOf("", {"link.nothing=2"}), "unknown key 'link.nothing'"));
    CHECK(contains(errorOf("", {"novalue"}), "expected section.key=value"));
    CHECK(contains(errorOf("", {"link.delay_ms=abc"}), "must be a number"));
  }
}

TEST_CASE("profiles load from a path, and a missing one is a clear error") {
  const std::string path = "test_profile_tmp.toml";
  { std::ofstream(path) << "[profile]\nname = \"mine\"\n[link]\ndelay_ms = 42\n"; }
  const Profile p = loadProfile("./" + path);
  CHECK(p.profile.name == "mine");
  CHECK(p.link.to_master.delay_ms == 42.0);
  std::remove(path.c_str());
  CHECK_THROWS_WITH_AS(loadProfile("./nope.toml"), doctest::Contains("nope.toml"), ConfigError);
  CHECK_THROWS_WITH_AS(loadProfile("nosuchname"), doctest::Contains("unknown profile 'nosuchname'"),
                       ConfigError);
}

TEST_CASE("threading, video and sweep keys") {
  const Profile d = loadProfile("default");
  CHECK(d.threading.mode == ThreadingMode::kMulti);
  CHECK(d.threading.time_slice_us == 0);
  CHECK(d.slave.threading.mode == ThreadingMode::kMulti);
  CHECK(d.video.width == 1280);
  CHECK(d.video.height == 720);
  CHECK(d.sweep.grid.empty());

  const Profile p =
      loadProfile("default", {"threading.mode=single", "threading.time_slice_us=500",
                              "video.fps=2.5", "slave.threading.cpus=1",
                              "sweep.grid=[\"video.fps=1,2\", \"video.quality=50\"]"});
  CHECK(p.threading.mode == ThreadingMode::kSingle);
  CHECK(p.threading.time_slice_us == 500);
  CHECK(p.video.fps == 2.5);
  CHECK(p.slave.threading.cpus == std::vector<int>{1});
  CHECK(p.sweep.grid == std::vector<std::string>{"video.fps=1,2", "video.quality=50"});
  // The dump reads back as the same profile.
  const Profile back = parseProfile(dumpProfile(p), "dump");
  CHECK(back.sweep.grid == p.sweep.grid);
  CHECK(back.threading.mode == ThreadingMode::kSingle);

  const Profile paper = loadProfile("sweep-paper");
  CHECK(paper.threading.cpus == std::vector<int>{0});
  CHECK(paper.sweep.grid.size() == 3);

  auto refused = [](const std::string& set) {
    try {
      (void)loadProfile("default", {set});
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK(refused("threading.mode=dual").find("threading.mode") != std::string::npos);
  CHECK(refused("video.fps=0.1").find("video.fps") != std::string::npos);
  CHECK(refused("video.quality=101").find("video.quality") != std::string::npos);
  CHECK(refused("video.width=641").find("video.width") != std::string::npos);
  CHECK(refused("sweep.grid=3").find("sweep.grid") != std::string::npos);
  CHECK(refused("net.slave_video_port=47010").find("slave_video_port") != std::string::npos);
  // At 70 % loss independent runs last 3.3 datagrams on average: bursts must be longer.
  CHECK_THROWS_WITH_AS(loadProfile("default", {"link.loss_burst=2", "link.loss=0.7"}),
                       doctest::Contains("link.to_slave.loss_burst' = 2.0 is shorter"),
                       ConfigError);
  CHECK(loadProfile("default", {"link.loss_burst=4", "link.loss=0.7"}).link.to_master.loss_burst ==
        4.0);
  CHECK(refused("link.loss_burst=0.5").find("link.loss_burst") != std::string::npos);
  CHECK_THROWS_WITH_AS(loadProfile("default", {"link.loss_burst=1.5", "link.loss=0.5"}),
                       doctest::Contains("(1 / (1 - loss) = 2.0)"), ConfigError);
}

TEST_CASE("the slave and the link keep off the master's CPUs by default") {
  const std::vector<int> online = onlineCpus();
  REQUIRE_FALSE(online.empty());
  const Profile free_cpus = loadProfile("default");
  CHECK(effectiveCpus(free_cpus, "slave").empty());
  CHECK(effectiveCpus(free_cpus, "link").empty());
  const Profile pinned = loadProfile("default", {"threading.cpus=" + std::to_string(online[0])});
  CHECK(effectiveCpus(pinned, "master") == std::vector<int>{online[0]});
  const std::vector<int> rest(online.begin() + 1, online.end());
  CHECK(effectiveCpus(pinned, "slave") == rest);
  CHECK(effectiveCpus(pinned, "link") == rest);
  // An explicit list wins.
  const Profile own = loadProfile("default", {"threading.cpus=0", "slave.threading.cpus=0"});
  CHECK(effectiveCpus(own, "slave") == std::vector<int>{0});
}

TEST_CASE("sync keys, and a calibrated motion model file replacing the model keys") {
  const tele::Profile d = tele::loadProfile("default");
  CHECK(d.sync.mode == SyncMode::kPredictive);
  CHECK(d.sync.model_a_s_per_mm == 0.022765);
  CHECK(d.sync.model_b_s == 0.457812);
  CHECK(d.op.wait_for_arm);
  CHECK_THROWS_AS(tele::loadProfile("default", {"sync.mode=sometimes"}), tele::ConfigError);
  CHECK_THROWS_AS(tele::loadProfile("default", {"sync.forgetting=1.5"}), tele::ConfigError);
  CHECK_THROWS_WITH_AS(tele::loadProfile("default", {"sync.arm_state_hz=2000"}),
                       doctest::Contains("sync.arm_state_hz"), tele::ConfigError);

  const std::string path = "/tmp/tele_test_motion_model.toml";
  {
    std::ofstream out(path);
    out << "[motion_model]\na_s_per_mm = 0.03\nb_s = 0.4\na_se_s_per_mm = 0.0001\n"
           "b_se_s = 0.002\nr2 = 0.99\nresidual_s = 0.005\nsamples = 30\nL_min_mm = 2.0\n"
           "L_max_mm = 60.0\narm = \"sim\"\nprofile = \"default\"\n";
  }
  const tele::Profile p = tele::loadProfile("default", {"sync.model_file=" + path});
  CHECK(p.sync.model_a_s_per_mm == 0.03);
  CHECK(p.sync.model_b_s == 0.4);
  std::remove(path.c_str());
  CHECK_THROWS_WITH_AS(tele::loadProfile("default", {"sync.model_file=" + path}),
                       doctest::Contains(path.c_str()), tele::ConfigError);
}

TEST_CASE("safety keys: the watchdog's timeouts and the slave's limits") {
  const Profile d = loadProfile("default");
  CHECK(d.safety.link_timeout_ms == 100.0);
  CHECK(d.safety.ft_stale_ms == 50.0);
  CHECK(d.safety.workspace_min_m == std::array<double, 3>{-0.3, -0.6, 0.0});
  CHECK(d.safety.workspace_max_m == std::array<double, 3>{0.9, 0.6, 1.0});
  CHECK(d.safety.max_hand_speed_m_per_s == 0.5);
  CHECK(d.safety.max_joint_speed_rad_per_s == 2.0);
  CHECK(d.safety.contact_stop_N == 40.0);

  const Profile p = parseProfile(R"(
[safety]
link_timeout_ms = 250
ft_stale_ms = 20
workspace_min_m = [0.1, -0.2, 0.05]
workspace_max_m = [0.6, 0.2, 0.5]
max_hand_speed_m_per_s = 0.25
max_joint_speed_rad_per_s = 1
contact_stop_N = 15.5
)",
                                 "t.toml", {"safety.contact_stop_N=12"});
  CHECK(p.safety.link_timeout_ms == 250.0);
  CHECK(p.safety.ft_stale_ms == 20.0);
  CHECK(p.safety.workspace_min_m == std::array<double, 3>{0.1, -0.2, 0.05});
  CHECK(p.safety.workspace_max_m == std::array<double, 3>{0.6, 0.2, 0.5});
  CHECK(p.safety.max_hand_speed_m_per_s == 0.25);
  CHECK(p.safety.max_joint_speed_rad_per_s == 1.0);
  CHECK(p.safety.contact_stop_N == 12.0);
  CHECK(contains(dumpProfile(p), "[safety]\n"));
  CHECK(contains(dumpProfile(p), "workspace_min_m = [0.1, -0.2, 0.05]"));
}

TEST_CASE("the contact keys moved to [world]; the bilateral keys load and are checked") {
  CHECK(contains(errorOf("[fts]\nstiffness_N_per_m = 500.0\n"),
                 "key 'fts.stiffness_N_per_m' has moved: use 'world.surface_stiffness_N_per_m'"));
  CHECK(contains(errorOf("", {"fts.tip_radius_m=0.02"}), "use 'world.tip_radius_m'"));
  const Profile p = parseProfile(
      "[world]\nsurface_stiffness_N_per_m = 933.0\n[operator]\ngrip = \"light\"\n"
      "task = \"press\"\n[operator.hand]\nstiffness_N_per_m = 120.0\n[slave]\n"
      "mode = \"servo\"\n[arm]\nmodel = \"mujoco\"\n",
      "test.toml");
  CHECK(p.world.surface_stiffness_N_per_m == 933.0);
  CHECK(p.op.grip == tele::Grip::kLight);
  CHECK(p.op.task == tele::OperatorTask::kPress);
  CHECK(p.op.hand_stiffness_N_per_m == 120.0);
  CHECK(p.slave.mode == tele::SlaveMode::kServo);
  CHECK(p.control.architecture == tele::ControlArchitecture::kDirect);
  CHECK(contains(errorOf("[operator]\ngrip = \"tight\"\n"),
                 "key 'operator.grip' = \"tight\" is not one of \"light\", \"firm\""));
  CHECK(contains(errorOf("[arm]\nmodel = \"gazebo\"\n"), "arm.model"));
  // Streamed setpoints need the arm in physics.
  CHECK(contains(errorOf("[slave]\nmode = \"servo\"\n[arm]\nmodel = \"sim\"\n"),
                 "key 'slave.mode' = \"servo\" needs arm.model = \"mujoco\""));
  // Passivity control holds back a servo's setpoint; a planner has none.
  CHECK(contains(errorOf("[control]\narchitecture = \"tdpa\"\n"),
                 "key 'control.architecture' = \"tdpa\" needs slave.mode = \"servo\""));
  CHECK(contains(errorOf("[control]\narchitecture = \"local_model\"\n"),
                 "key 'control.architecture' = \"local_model\" needs slave.mode = \"servo\""));
  CHECK(contains(errorOf("[control]\nmodel_min_stiffness_N_per_m = 5000.0\n"
                         "model_max_stiffness_N_per_m = 4000.0\n"),
                 "control.model_min_stiffness_N_per_m' must be below"));
  // A servo reports no motions for blocking to wait for.
  CHECK(contains(errorOf("[slave]\nmode = \"servo\"\n[sync]\nmode = \"blocking\"\n"),
                 "key 'sync.mode' = \"blocking\" needs slave.mode = \"planner\""));
  // The bilateral experiment's profile is built in and loads.
  const Profile s = loadProfile("stability");
  CHECK(s.slave.mode == tele::SlaveMode::kServo);
  CHECK(s.arm.model == "mujoco");
}

TEST_CASE("the moved link timeout and bad safety values are refused with the key named") {
  SUBCASE("net.link_timeout_ms names its new key, in a file and in --set") {
    const auto e = errorOf("[net]\nlink_timeout_ms = 100.0\n");
    CHECK(contains(e,
                   "test.toml: key 'net.link_timeout_ms' has moved: use 'safety.link_timeout_ms'"));
    const auto s = errorOf("", {"net.link_timeout_ms=50"});
    CHECK(contains(s, "--set net.link_timeout_ms=50"));
    CHECK(contains(s, "use 'safety.link_timeout_ms'"));
  }
  SUBCASE("out of range, wrong type") {
    CHECK(contains(errorOf("[safety]\nlink_timeout_ms = 1\n"),
                   "key 'safety.link_timeout_ms' = 1.0 is out of range"));
    CHECK(contains(errorOf("[safety]\nft_stale_ms = 0\n"), "key 'safety.ft_stale_ms'"));
    CHECK(contains(errorOf("[safety]\nmax_hand_speed_m_per_s = 0\n"),
                   "key 'safety.max_hand_speed_m_per_s' = 0.0 is out of range"));
    CHECK(contains(errorOf("[safety]\nmax_joint_speed_rad_per_s = -1\n"), "out of range"));
    CHECK(contains(errorOf("[safety]\ncontact_stop_N = nan\n"),
                   "key 'safety.contact_stop_N' = nan is out of range"));
    CHECK(contains(errorOf("[safety]\ncontact_stop_N = \"high\"\n"), "must be a number"));
    CHECK(contains(errorOf("[safety]\nworkspace_min_m = [0, 0]\n"),
                   "key 'safety.workspace_min_m' must be an array of three numbers"));
    CHECK(contains(errorOf("[safety]\nworkspace_max_m = [0, 0, 100]\n"),
                   "key 'safety.workspace_max_m' = 100.0 is out of range"));
  }
  SUBCASE("heartbeats slower than the link timeout, a stale time shorter than the FT period") {
    CHECK(contains(errorOf("", {"net.heartbeat_ms=150"}),
                   "key 'net.heartbeat_ms' = 150.0 must be below safety.link_timeout_ms = 100.0"));
    CHECK(contains(errorOf("", {"safety.ft_stale_ms=1"}),
                   "key 'safety.ft_stale_ms' = 1.0 must exceed the FT sample period"));
  }
  SUBCASE("an empty or inverted workspace box") {
    const auto e =
        errorOf("[safety]\nworkspace_min_m = [0, 0, 0.5]\nworkspace_max_m = [1, 1, 0.5]\n");
    CHECK(contains(e, "test.toml: key 'safety.workspace_min_m' must be below"));
    CHECK(contains(e, "z: 0.5 is not below 0.5"));
    CHECK(contains(errorOf("", {"safety.workspace_max_m=[-0.5, 1, 1]"}),
                   "x: -0.3 is not below -0.5"));
  }
}
