// tele-stability: the bilateral experiment (docs/bilateral.md). A grid of link delay x surface
// stiffness x grip (x architecture), each point a lockstep session on virtual time of the press
// task through the MuJoCo arm in servo mode, repeated with different operator seeds; the medians
// in stability.csv beside the one-axis model's prediction, and figures: the stability map per grip
// (measured points over the model's boundary), generated energy, oscillation and force error vs
// delay, and force-vs-time traces at a stable and an unstable corner of the grid.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>

#include "tele/config/cli.hpp"
#include "tele/core/error.hpp"
#include "tele/sim/hand_stylus.hpp"
#include "tele/sim/mujoco_arm.hpp"
#include "tele/tools/bilateral_model.hpp"
#include "tele/tools/lockstep.hpp"
#include "tele/tools/svg_plot.hpp"
#include "tele/tools/table.hpp"

namespace {

// A point is unstable when the channel generated this much energy at some moment (slave units,
// J), the hand force oscillated this much during the press, or the tool lost contact.
constexpr double kGeneratedLimitJ = 0.1;
constexpr double kOscillationLimitN = 0.05;

std::vector<double> parseList(const std::string& s, const std::string& what) {
  std::vector<double> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(v) || v < 0) {
      throw tele::ConfigError(what + ": '" + item + "' is not a non-negative number");
    }
    out.push_back(v);
  }
  if (out.empty()) throw tele::ConfigError(what + ": empty list");
  return out;
}

// The one-axis model of a profile's loop: the grip's hand with the stylus's mass, the servo's
// gains on the arm's apparent mass along the surface normal (measured on the MuJoCo model at
// home), the surface, the scales. Coulomb friction, the force clamp and the rate limit are not in
// it (docs/bilateral.md).
tele::tools::OneAxisLoop modelOf(const tele::Profile& p, double m_slave_kg) {
  const tele::HandParams h = tele::gripPreset(p.op.grip);
  tele::tools::OneAxisLoop l;
  l.m_kg = h.mass_kg + p.op.stylus_mass_kg;
  l.b_Ns_per_m = h.damping_Ns_per_m;
  l.k_hand_N_per_m = h.stiffness_N_per_m;
  l.position_scale = p.master.position_scale;
  l.force_scale = p.master.force_scale;
  l.rate_hz = p.master.haptic_rate_hz;
  l.ideal_servo = false;
  l.m_slave_kg = m_slave_kg;
  l.k_servo_N_per_m = p.arm.servo_stiffness_N_per_m;
  l.d_servo_Ns_per_m = 2.0 * p.arm.servo_damping_ratio *
                       std::sqrt(p.arm.servo_stiffness_N_per_m * p.arm.servo_reference_mass_kg);
  l.k_env_N_per_m = p.world.surface_stiffness_N_per_m;
  l.b_env_Ns_per_m = p.world.surface_damping_Ns_per_m;
  return l;
}

struct Point {
  double delay_ms = 0.0, k_env = 0.0;
  std::string grip;
  std::string arch;
  std::vector<double> gen_max, osc, hz, losses, f_err, felt, meas, drag, pos_err, hand, chatter,
      press_err, drift, r_err, s_err, s_err_aligned, s_felt, s_meas, converge, hyst;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "tele-stability: bilateral control's stability and transparency over a grid of architecture, "
      "link "
      "delay, surface stiffness and grip, each point a lockstep session of the press task; "
      "writes stability.csv and SVG figures",
      "tele-stability"};
  tele::CommonArgs args;
  args.profile = "stability";
  tele::addCommonOptions(app, args);
  for (const char* o : {"--metrics-out", "--threading", "--insecure"}) {
    app.remove_option(app.get_option(o));
  }
  app.get_option("--duration")->description("Virtual seconds per run (default: the task's 14)");
  std::string out = "out/stability";
  std::string delays = "0.5,5,25,50,100,250";
  // Felt 0.2, 0.7 and 2 N/mm at the stylus after the default scales (x force 0.25, x position 3).
  std::string stiffness = "267,933,2667";
  std::string grips = "light,firm";
  std::string archs = "direct,tdpa,local_model";
  int repeats = 3;
  app.add_option("--out", out, "Directory for stability.csv and the figures")
      ->capture_default_str();
  app.add_option("--delays", delays, "One-way link delays (ms), comma separated")
      ->capture_default_str();
  app.add_option("--stiffness", stiffness, "Surface stiffnesses (N/m), comma separated")
      ->capture_default_str();
  app.add_option("--grips", grips, "Grips (light, firm), comma separated")->capture_default_str();
  app.add_option("--architectures", archs,
                 "Control architectures (control.architecture), comma separated")
      ->capture_default_str();
  app.add_option("--repeats", repeats, "Runs per point (operator seeds 1..N)")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  return tele::runMain(argc, argv, app, [&] {
    const tele::Profile base = args.load();
    const std::vector<double> ds = parseList(delays, "--delays");
    const std::vector<double> ks = parseList(stiffness, "--stiffness");
    std::vector<std::string> gs;
    std::stringstream gin(grips);
    for (std::string g; std::getline(gin, g, ',');) {
      if (!tele::parseEnum<tele::Grip>(g)) throw tele::ConfigError("--grips: '" + g + "' unknown");
      gs.push_back(g);
    }
    std::vector<std::string> as;
    std::stringstream ain(archs);
    for (std::string a; std::getline(ain, a, ',');) {
      if (!tele::parseEnum<tele::ControlArchitecture>(a)) {
        throw tele::ConfigError("--architectures: '" + a + "' unknown");
      }
      as.push_back(a);
    }
    tele::configureLogging(base, "stability");
    std::filesystem::create_directories(out);

    // Traces at two corners of the grid: the last grip on the softest surface at the shortest
    // delay (stable, if anything is) and the first grip on the stiffest at the longest.
    const auto traceIfCorner = [&](const std::string& a, const std::string& g, double k, double d,
                                   const std::string& csv) {
      const bool calm = g == gs.back() && k == ks.front() && d == ds.front();
      const bool wild = g == gs.front() && k == ks.back() && d == ds.back();
      if (!calm && !wild) return;
      const std::string name = "trace_" + a + "_" + g + "_" + tele::tools::csvNumber(k) + "Npm_" +
                               tele::tools::csvNumber(d) + "ms";
      std::ofstream(out + "/" + name + ".csv") << csv;
      tele::tools::Plot plot;
      plot.title = "Force on the hand, " + a + ", " + g + " grip, " + tele::tools::csvNumber(k) +
                   " N/m, " + tele::tools::csvNumber(d) + " ms one way";
      plot.x_label = "time [s]";
      plot.y_label = "force along z [N]";
      plot.series.push_back({"force on the hand", "#2166ac", false, {}, false, true});
      plot.series.push_back(
          {"measured contact force x force_scale", "#b2182b", true, {}, false, true});
      std::istringstream lines(csv);
      std::string line;
      std::getline(lines, line);  // the header
      while (std::getline(lines, line)) {
        double t = 0, f_hand = 0, f_contact = 0;
        if (std::sscanf(line.c_str(), "%lf,%lf,%lf", &t, &f_hand, &f_contact) != 3) continue;
        plot.series[0].points.push_back({t, f_hand});
        plot.series[1].points.push_back({t, f_contact});
      }
      std::ofstream(out + "/" + name + ".svg") << tele::tools::renderSvg(plot);
    };

    std::vector<Point> points;
    const size_t runs =
        as.size() * ds.size() * ks.size() * gs.size() * static_cast<size_t>(repeats);
    size_t done = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (const std::string& a : as) {
      for (const std::string& g : gs) {
        for (double k : ks) {
          for (double d : ds) {
            Point pt;
            pt.delay_ms = d;
            pt.k_env = k;
            pt.grip = g;
            pt.arch = a;
            for (int r = 1; r <= repeats; ++r) {
              std::vector<std::string> set = args.overrides();
              set.push_back("link.enabled=true");
              set.push_back("link.delay_ms=" + tele::tools::csvNumber(d));
              set.push_back("world.surface_stiffness_N_per_m=" + tele::tools::csvNumber(k));
              set.push_back("operator.grip=" + g);
              set.push_back("control.architecture=" + a);
              set.push_back("operator.seed=" + std::to_string(r));
              const tele::Profile p = tele::loadProfile(args.profile, set);
              tele::LockstepOptions o;
              o.duration_s = args.duration_s > 0 ? args.duration_s : 14.0;
              o.bilateral = true;
              const tele::LockstepResult res = tele::runLockstep(p, o);
              if (r == 1) traceIfCorner(a, g, k, d, res.trace_csv);
              const nlohmann::json& b = res.master["bilateral"];
              pt.gen_max.push_back(b["energy_J"]["generated_max"].get<double>());
              pt.osc.push_back(b["oscillation"]["rms_N"].get<double>());
              pt.hz.push_back(b["oscillation"]["dominant_hz"].get<double>());
              pt.losses.push_back(b["oscillation"]["contact_losses"].get<double>());
              pt.f_err.push_back(b["transparency"]["force_error_rms_N"].get<double>());
              pt.felt.push_back(b["transparency"]["felt_stiffness_N_per_mm"].get<double>());
              pt.meas.push_back(b["transparency"]["measured_stiffness_N_per_mm"].get<double>());
              pt.drag.push_back(b["transparency"]["free_motion_drag_rms_N"].get<double>());
              pt.pos_err.push_back(b["transparency"]["position_error_rms_mm"].get<double>());
              pt.hand.push_back(b["transparency"]["hand_force_mean_N"].get<double>());
              pt.chatter.push_back(b["oscillation"]["above_50hz_rms_N"].get<double>());
              pt.press_err.push_back(b["transparency"]["press_position_error_mm"].get<double>());
              pt.drift.push_back(b["transparency"]["position_drift_end_mm"].get<double>());
              const nlohmann::json& tr = b["transparency"];
              pt.r_err.push_back(tr["rendered_force_error_rms_N"].get<double>());
              pt.s_err.push_back(tr["settled"]["rendered_force_error_rms_N"].get<double>());
              pt.s_err_aligned.push_back(
                  tr["settled"]["rendered_force_error_aligned_rms_N"].get<double>());
              pt.hyst.push_back(tr["hysteresis_ratio"].get<double>());
              pt.s_felt.push_back(tr["settled"]["felt_stiffness_N_per_mm"].get<double>());
              pt.s_meas.push_back(tr["settled"]["measured_stiffness_N_per_mm"].get<double>());
              // The local model's: from its first estimate in contact to the rendering's
              // agreement with it (-1: none, or another architecture).
              pt.converge.push_back(
                  res.master.contains("local_model")
                      ? res.master["local_model"]["first_convergence_ms"].get<double>()
                      : -1.0);
              ++done;
              const double el =
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
              std::cerr << "\r[" << done << "/" << runs << "] " << a << " " << g << " k=" << k
                        << " N/m delay " << d << " ms  ETA " << std::fixed << std::setprecision(0)
                        << el / static_cast<double>(done) * static_cast<double>(runs - done)
                        << " s   " << std::flush;
            }
            points.push_back(std::move(pt));
          }
        }
      }
    }
    std::cerr << "\n";

    // The table: medians per point, the verdict, and the model's prediction beside it.
    std::string csv = tele::tools::csvLine({"architecture",
                                            "grip",
                                            "delay_ms",
                                            "surface_stiffness_N_per_m",
                                            "felt_nominal_N_per_mm",
                                            "repeats",
                                            "generated_max_J",
                                            "oscillation_rms_N",
                                            "dominant_hz",
                                            "contact_losses",
                                            "force_error_rms_N",
                                            "felt_stiffness_N_per_mm",
                                            "measured_stiffness_N_per_mm",
                                            "free_motion_drag_N",
                                            "position_error_rms_mm",
                                            "hand_force_mean_N",
                                            "above_50hz_rms_N",
                                            "press_position_error_mm",
                                            "position_drift_end_mm",
                                            "rendered_force_error_rms_N",
                                            "settled_rendered_force_error_rms_N",
                                            "settled_rendered_force_error_aligned_rms_N",
                                            "hysteresis_ratio",
                                            "settled_felt_stiffness_N_per_mm",
                                            "settled_measured_stiffness_N_per_mm",
                                            "model_convergence_ms",
                                            "stable",
                                            "model_stable",
                                            "model_critical_delay_ms",
                                            "model_hz"});
    const double m_slave_kg = [&] {
      tele::MujocoArmParams a;
      a.model_file = base.arm.model_file;
      const tele::WorkCell cell = tele::WorkCell::standard();
      return tele::MujocoArm(a, cell).apparentMassKg(tele::Vec3::UnitZ());
    }();
    std::map<std::string, tele::tools::Plot> maps;
    const auto newPlot = [](const char* title, const char* y) {
      tele::tools::Plot pl;
      pl.title = title;
      pl.x_label = "one-way delay [ms]";
      pl.y_label = y;
      return pl;
    };
    tele::tools::Plot energy =
        newPlot("Channel energy generated (running maximum) vs delay", "generated energy max [J]");
    tele::tools::Plot osc =
        newPlot("Hand force oscillation during the press vs delay", "oscillation RMS [N]");
    tele::tools::Plot ferr =
        newPlot("Force tracking error during the press vs delay", "force error RMS [N]");
    const char* colors[] = {"#2166ac", "#1b7837", "#b2182b", "#762a83", "#e08214", "#4d4d4d"};
    // One colour per grip and stiffness; the architectures other than direct dashed.
    std::map<std::string, const char*> colour_of;
    std::map<std::string, size_t> series_of;
    int agree = 0, total = 0;
    for (const Point& pt : points) {
      std::vector<std::string> set = args.overrides();
      set.push_back("world.surface_stiffness_N_per_m=" + tele::tools::csvNumber(pt.k_env));
      set.push_back("operator.grip=" + pt.grip);
      set.push_back("control.architecture=" + pt.arch);
      const tele::Profile p = tele::loadProfile(args.profile, set);
      const tele::tools::OneAxisLoop loop = modelOf(p, m_slave_kg);
      const tele::tools::StabilityPrediction pred = tele::tools::predictStability(loop);
      const bool model_stable = tele::tools::predictedStable(loop, pt.delay_ms * 1e-3);
      const double losses = tele::tools::median(pt.losses);
      // A dynamic press (operator.push_swing) swings the force on purpose: its verdict is the
      // energy's and the contact's only.
      const bool calm = p.op.push_swing > 0.0 || tele::tools::median(pt.osc) < kOscillationLimitN;
      const bool stable =
          tele::tools::median(pt.gen_max) < kGeneratedLimitJ && calm && losses < 0.5;
      // The model is of direct feedback.
      if (p.control.architecture == tele::ControlArchitecture::kDirect) {
        agree += stable == model_stable ? 1 : 0;
        ++total;
      }
      const double felt_nominal = pt.k_env * p.master.force_scale * p.master.position_scale * 1e-3;
      csv += tele::tools::csvLine(
          {tele::enumName(p.control.architecture),
           pt.grip,
           tele::tools::csvNumber(pt.delay_ms),
           tele::tools::csvNumber(pt.k_env),
           tele::tools::csvNumber(felt_nominal),
           std::to_string(repeats),
           tele::tools::csvNumber(tele::tools::median(pt.gen_max)),
           tele::tools::csvNumber(tele::tools::median(pt.osc)),
           tele::tools::csvNumber(tele::tools::median(pt.hz)),
           tele::tools::csvNumber(losses),
           tele::tools::csvNumber(tele::tools::median(pt.f_err)),
           tele::tools::csvNumber(tele::tools::median(pt.felt)),
           tele::tools::csvNumber(tele::tools::median(pt.meas)),
           tele::tools::csvNumber(tele::tools::median(pt.drag)),
           tele::tools::csvNumber(tele::tools::median(pt.pos_err)),
           tele::tools::csvNumber(tele::tools::median(pt.hand)),
           tele::tools::csvNumber(tele::tools::median(pt.chatter)),
           tele::tools::csvNumber(tele::tools::median(pt.press_err)),
           tele::tools::csvNumber(tele::tools::median(pt.drift)),
           tele::tools::csvNumber(tele::tools::median(pt.r_err)),
           tele::tools::csvNumber(tele::tools::median(pt.s_err)),
           tele::tools::csvNumber(tele::tools::median(pt.s_err_aligned)),
           tele::tools::csvNumber(tele::tools::median(pt.hyst)),
           tele::tools::csvNumber(tele::tools::median(pt.s_felt)),
           tele::tools::csvNumber(tele::tools::median(pt.s_meas)),
           tele::tools::csvNumber(tele::tools::median(pt.converge)),
           stable ? "1" : "0",
           model_stable ? "1" : "0",
           tele::tools::csvNumber(pred.stable_any_delay ? INFINITY
                                                        : pred.critical_one_way_delay_s * 1e3),
           tele::tools::csvNumber(pred.frequency_hz)});

      // The map: delay (log axis as log10) x felt stiffness, a dot per point by verdict.
      tele::tools::Plot& map = maps[pt.arch + "_" + pt.grip];
      if (map.series.empty()) {
        map.title = "Stability map, " + pt.arch + ", " + pt.grip + " grip";
        map.x_label = "log10 one-way delay [ms]";
        map.y_label = "nominal felt stiffness [N/mm]";
        map.series.push_back({"stable (measured)", "#1b7837", false, {}, true, false});
        map.series.push_back({"unstable (measured)", "#b2182b", false, {}, true, false});
        map.series.push_back({"model: critical delay", "#4d4d4d", true, {}, false, false});
        map.notes.push_back(
            "model: one-axis hand, device, delay, servo, surface (docs/bilateral.md)");
      }
      map.series[stable ? 0 : 1].points.push_back({std::log10(pt.delay_ms), felt_nominal});
      // The model's boundary: one point per stiffness (where it stands some delay at all).
      if (pt.delay_ms == ds.front() && !pred.stable_any_delay &&
          pred.critical_one_way_delay_s > 0) {
        map.series[2].points.push_back(
            {std::log10(pred.critical_one_way_delay_s * 1e3), felt_nominal});
      }
      const std::string key =
          pt.arch + ", " + pt.grip + ", " + tele::tools::csvNumber(felt_nominal) + " N/mm";
      if (!series_of.count(key)) {
        series_of[key] = energy.series.size();
        const std::string look = pt.grip + " " + tele::tools::csvNumber(pt.k_env);
        if (!colour_of.count(look)) colour_of[look] = colors[colour_of.size() % 6];
        const char* c = colour_of[look];
        const bool dashed = pt.arch != "direct";
        energy.series.push_back({key, c, dashed, {}, false, false});
        osc.series.push_back({key, c, dashed, {}, false, false});
        ferr.series.push_back({key, c, dashed, {}, false, false});
      }
      const size_t si = series_of[key];
      energy.series[si].points.push_back({pt.delay_ms, tele::tools::median(pt.gen_max)});
      osc.series[si].points.push_back({pt.delay_ms, tele::tools::median(pt.osc)});
      ferr.series[si].points.push_back({pt.delay_ms, tele::tools::median(pt.f_err)});
    }
    std::ofstream(out + "/stability.csv") << csv;
    for (auto& [name, plot] : maps) {
      std::ofstream(out + "/stability_map_" + name + ".svg") << tele::tools::renderSvg(plot);
    }
    std::ofstream(out + "/energy_vs_delay.svg") << tele::tools::renderSvg(energy);
    std::ofstream(out + "/oscillation_vs_delay.svg") << tele::tools::renderSvg(osc);
    std::ofstream(out + "/force_error_vs_delay.svg") << tele::tools::renderSvg(ferr);
    std::cout << "tele-stability: " << points.size() << " points x " << repeats
              << " repeats; measured and model agree on " << agree << " of " << total
              << "; results in " << out << "/stability.csv" << std::endl;
    return 0;
  });
}
