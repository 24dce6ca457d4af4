// The closed haptic loop (docs/bilateral.md) in lockstep on virtual time: the operator's hand
// presses the table through the MuJoCo arm in servo mode with direct force feedback. Without
// delay on a soft surface the loop is stable and transparent; over a long delay on a stiff surface
// with a light grip it is not, as theory says. These are the physics' results, not timings.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/core/error.hpp"
#include "tele/sim/bilateral_record.hpp"
#include "tele/tools/lockstep.hpp"

namespace {

tele::LockstepResult pressSession(const std::string& grip, double delay_ms, double k_env,
                                  std::vector<std::string> extra = {}) {
  extra.insert(extra.end(), {"operator.grip=" + grip, "link.delay_ms=" + std::to_string(delay_ms),
                             "world.surface_stiffness_N_per_m=" + std::to_string(k_env)});
  const tele::Profile p = tele::loadProfile("stability", extra);
  tele::LockstepOptions o;
  o.duration_s = 14.0;
  o.bilateral = true;
  tele::LockstepResult r = tele::runLockstep(p, o);
  CHECK(r.slave["physics"]["faults"].get<int>() == 0);
  return r;
}

nlohmann::json press(const std::string& grip, double delay_ms, double k_env) {
  return pressSession(grip, delay_ms, k_env).master["bilateral"];
}

}  // namespace

TEST_CASE("no delay, soft surface: stable with either grip, the felt stiffness the measured one") {
  for (const char* grip : {"light", "firm"}) {
    CAPTURE(grip);
    const nlohmann::json b = press(grip, 0.5, 267.0);
    CHECK(b["dropped"].get<int>() == 0);
    CHECK(b["oscillation"]["press_s"].get<double>() > 3.0);
    CHECK(b["oscillation"]["contact_losses"].get<int>() == 0);
    CHECK(b["oscillation"]["rms_N"].get<double>() < 0.05);
    // The channel generates (almost) nothing at any moment: what it stored it gave back.
    CHECK(b["energy_J"]["generated_max"].get<double>() < 0.05);
    const auto& t = b["transparency"];
    CHECK(t["measured_stiffness_N_per_mm"].get<double>() == doctest::Approx(0.2).epsilon(0.05));
    CHECK(t["stiffness_ratio"].get<double>() == doctest::Approx(1.0).epsilon(0.2));
    CHECK(t["free_motion_drag_rms_N"].get<double>() < 0.2);
    CHECK(t["hand_force_mean_N"].get<double>() > 0.2);
  }
}

TEST_CASE(
    "250 ms each way, stiff surface, light grip: the loop oscillates, the channel is active") {
  const nlohmann::json b = press("light", 250.0, 2667.0);
  CHECK(b["oscillation"]["contact_losses"].get<int>() > 0);
  CHECK(b["oscillation"]["rms_N"].get<double>() > 0.2);
  // A delay-driven oscillation: its period about twice the round trip or longer.
  CHECK(b["oscillation"]["dominant_hz"].get<double>() < 2.0);
  CHECK(b["energy_J"]["generated_max"].get<double>() > 0.1);
}

TEST_CASE(
    "local model, 250 ms each way: stable where direct feedback is not, and what the hand feels "
    "is the surface the slave measured, learnt from a prior 2.7 times too soft") {
  // The stiff surface and the light grip (direct feedback oscillates above); then a 1 cm block
  // the prior does not have at all, on the medium surface.
  struct Case {
    double k_env;
    std::vector<std::string> extra;
    double surface_mm;  // the tool centre's plane: the surface a tip radius below
  };
  const Case cases[] = {{2667.0, {}, 10.0}, {933.0, {"world.block_height_m=0.01"}, 20.0}};
  for (const Case& c : cases) {
    CAPTURE(c.k_env);
    std::vector<std::string> extra = c.extra;
    extra.push_back("control.architecture=local_model");
    const tele::LockstepResult r = pressSession("light", 250.0, c.k_env, extra);
    const nlohmann::json& b = r.master["bilateral"];
    CHECK(b["oscillation"]["contact_losses"].get<int>() == 0);
    CHECK(b["oscillation"]["rms_N"].get<double>() < 0.05);
    CHECK(b["energy_J"]["generated_max"].get<double>() < 0.1);
    const auto& settled = b["transparency"]["settled"];
    CHECK(settled["felt_stiffness_N_per_mm"].get<double>() ==
          doctest::Approx(settled["measured_stiffness_N_per_mm"].get<double>()).epsilon(0.2));
    CHECK(settled["rendered_force_error_rms_N"].get<double>() < 0.05);  // 10 % of the push
    CHECK(b["transparency"]["hand_force_mean_N"].get<double>() > 0.35);
    // The master's model is the slave's estimate, not the profile's surface: it started from
    // the prior (1000 N/m on the table) and learnt the stiffness and the plane.
    const nlohmann::json& model = r.master["local_model"];
    CHECK(model["rendered"]["stiffness_N_per_m"].get<double>() ==
          doctest::Approx(c.k_env).epsilon(0.05));
    CHECK(model["rendered"]["point_mm"][2].get<double>() ==
          doctest::Approx(c.surface_mm).epsilon(0.05));
    CHECK(model["estimates"]["refused"].get<int>() == 0);
    CHECK(model["first_convergence_ms"].get<double>() > 0.0);
    CHECK(model["first_convergence_ms"].get<double>() < 2000.0);
    CHECK(r.slave["local_model"]["episodes"].get<int>() >= 1);
  }
}

// A made-up session of 2 s at 1 kHz: the master port delivers 1 W for 1 s, then absorbs 1 W for
// 1 s; with `touches`, the slave's tool touches twice for 0.5 s, 2 N at 1 mm (2000 N/m), its
// port still.
struct MadeUp {
  explicit MadeUp(bool touches) : p(tele::loadProfile("default")), m(3000), s(3000) {
    p.master.position_scale = 1.0;
    p.master.force_scale = 1.0;
    for (int i = 0; i <= 2000; ++i) {
      tele::MasterPortSample a;
      a.t_ns = int64_t{i} * 1'000'000;
      a.f_motor_N = tele::Vec3(0.0, 0.0, 1.0);
      a.v_stylus_m_per_s = tele::Vec3(0.0, 0.0, i <= 1000 ? 1.0 : -1.0);
      m.push(a);
      tele::SlavePortSample b;
      b.t_ns = a.t_ns;
      b.contact = touches && ((i > 200 && i <= 700) || (i > 1200 && i <= 1700));
      if (b.contact) {
        b.f_contact_N = tele::Vec3(0.0, 0.0, 2.0);
        b.penetration_m = 1e-3;
      }
      s.push(b);
    }
  }
  tele::Profile p;
  tele::PortLog<tele::MasterPortSample> m;
  tele::PortLog<tele::SlavePortSample> s;
};

TEST_CASE("the channel's energy: each port's power integrated, the running maximum kept") {
  // Generated energy peaks at 1 J (scaled) and ends at 0.
  const MadeUp session(false);
  const tele::Profile& p = session.p;
  const auto& m = session.m;
  const auto& s = session.s;
  const nlohmann::json j = tele::bilateralFigures(p, tele::Vec3::Zero(), 0.0, m, s);
  CHECK(j["energy_J"]["master_port_out"].get<double>() == doctest::Approx(1.0).epsilon(0.01));
  CHECK(j["energy_J"]["master_port_in"].get<double>() == doctest::Approx(1.0).epsilon(0.01));
  CHECK(j["energy_J"]["generated_max"].get<double>() == doctest::Approx(1.0).epsilon(0.01));
  CHECK(std::abs(j["energy_J"]["generated"].get<double>()) < 0.01);
}

TEST_CASE("each side's figures alone: its port's energy, the slave's contact, the same values") {
  const MadeUp session(true);
  const tele::Profile& p = session.p;
  const auto& m = session.m;
  const auto& s = session.s;
  const nlohmann::json both = tele::bilateralFigures(p, tele::Vec3::Zero(), 0.0, m, s);
  const nlohmann::json mj = tele::masterPortFigures(p, tele::Vec3::Zero(), 0.0, m);
  const nlohmann::json sj = tele::slavePortFigures(p, s);
  CHECK(mj["side"] == "master");
  CHECK(mj["energy_J"]["master_port_out"].get<double>() ==
        doctest::Approx(both["energy_J"]["master_port_out"].get<double>()));
  CHECK(mj["energy_J"]["master_port_in"].get<double>() ==
        doctest::Approx(both["energy_J"]["master_port_in"].get<double>()));
  CHECK_FALSE(mj.contains("oscillation"));  // no press in this script
  CHECK(sj["side"] == "slave");
  CHECK(sj["contact"]["episodes"] == 2);
  CHECK(sj["contact"]["time_s"].get<double>() == doctest::Approx(1.0).epsilon(0.01));
  CHECK(sj["contact"]["measured_stiffness_N_per_mm"].get<double>() == doctest::Approx(2.0));
  CHECK(sj["contact"]["force_mean_N"].get<double>() == doctest::Approx(2.0));
}

TEST_CASE("a port log survives its CSV exactly; anything else is refused naming file and line") {
  tele::PortLog<tele::MasterPortSample> m(10);
  tele::PortLog<tele::SlavePortSample> s(10);
  for (int i = 0; i < 5; ++i) {
    m.push({int64_t{1} << 50 | i, tele::Vec3(0.1 * i, -1.0 / 3.0, 2e-9), tele::Vec3(1, 2, 3),
            tele::Vec3(-0.5, 0, 1e300), tele::Vec3(0, 0, 0.25), i == 2, i == 3});
    s.push({int64_t{1} << 50 | i, tele::Vec3(0.4, 0.0, 0.1 / 7.0), tele::Vec3::Zero(),
            tele::Vec3(0, 0, 3.5), 1e-4 * i, i % 2 == 0});
  }
  const std::string dir = (std::filesystem::temp_directory_path() / "tele_port_log").string();
  std::filesystem::create_directories(dir);
  tele::writePortLogCsv(dir + "/m.csv", m);
  tele::writePortLogCsv(dir + "/s.csv", s);
  const auto m2 = tele::readMasterPortLogCsv(dir + "/m.csv");
  const auto s2 = tele::readSlavePortLogCsv(dir + "/s.csv");
  REQUIRE(m2->count() == 5);
  REQUIRE(s2->count() == 5);
  for (size_t i = 0; i < 5; ++i) {
    CHECK((*m2)[i].t_ns == m[i].t_ns);
    CHECK((*m2)[i].p_stylus_m == m[i].p_stylus_m);
    CHECK((*m2)[i].f_motor_N == m[i].f_motor_N);
    CHECK((*m2)[i].f_on_hand_N == m[i].f_on_hand_N);
    CHECK((*m2)[i].press == m[i].press);
    CHECK((*m2)[i].free_motion == m[i].free_motion);
    CHECK((*s2)[i].p_tool_m == s[i].p_tool_m);
    CHECK((*s2)[i].penetration_m == s[i].penetration_m);
    CHECK((*s2)[i].contact == s[i].contact);
  }
  // The other side's log, a damaged line, time going backwards, a missing file.
  const auto errorOf = [](const auto& read) {
    try {
      read();
    } catch (const tele::Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  CHECK(errorOf([&] {
          (void)tele::readMasterPortLogCsv(dir + "/s.csv");
        }).find("is not a port log of this side") != std::string::npos);
  {
    std::ifstream in(dir + "/s.csv");
    std::string header, line;
    std::getline(in, header);
    std::ofstream out(dir + "/bad.csv", std::ios::trunc);
    out << header << "\n1,2,3\n";
    std::ofstream back(dir + "/back.csv", std::ios::trunc);
    back << header << "\n5,0,0,0,0,0,0,0,0,0,0,1\n4,0,0,0,0,0,0,0,0,0,0,1\n";
  }
  CHECK(errorOf([&] {
          (void)tele::readSlavePortLogCsv(dir + "/bad.csv");
        }).find("bad.csv' line 2: not 12 comma-separated numbers") != std::string::npos);
  CHECK(errorOf([&] {
          (void)tele::readSlavePortLogCsv(dir + "/back.csv");
        }).find("back.csv' line 3: time goes backwards") != std::string::npos);
  CHECK(errorOf([&] {
          (void)tele::readSlavePortLogCsv(dir + "/none.csv");
        }).find("cannot read the port log") != std::string::npos);
}

TEST_CASE(
    "servo mode over 50 ms: the predictive VR arm replays the servo's lag behind the setpoint") {
  // The pick and place streamed to the MuJoCo arm's servo. Unsynchronised, the VR arm shows the
  // setpoint as it is sent: ahead of the tool by the link and by the servo's tracking lag. The
  // predictive display runs the servo's law on each setpoint from its arrival on.
  double p95[2] = {0.0, 0.0};
  int i = 0;
  for (const char* mode : {"off", "predictive"}) {
    const tele::Profile p =
        tele::loadProfile("default", {"slave.mode=servo", std::string("sync.mode=") + mode,
                                      "link.delay_ms=50", "video.enabled=false"});
    tele::LockstepOptions o;
    o.duration_s = 30.0;
    const tele::LockstepResult r = tele::runLockstep(p, o);
    const nlohmann::json& sy = r.master["sync"];
    CHECK(sy["discrepancy_mm"]["count"].get<uint64_t>() > 1000);
    CHECK(r.slave["safety"]["stops"] == 0);
    p95[i++] = sy["discrepancy_mm_p95"].get<double>();
  }
  MESSAGE("discrepancy p95: off " << p95[0] << " mm, predictive " << p95[1] << " mm");
  CHECK(p95[0] > 5.0);
  CHECK(p95[1] < 0.2 * p95[0]);
  CHECK(p95[1] < 1.5);
}
