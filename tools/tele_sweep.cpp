// tele-sweep: the paper's latency sweep (its section 4.3, Figures 8 and 9), as a user runs it.
//
// For every point of a grid of profile settings (the cross product of its axes, from the
// profile's [sweep] grid and --grid), runs --repeats whole tele-demo sessions (slave, link
// emulator and master processes on loopback) of --duration seconds, then writes one row per
// point, medians over the repeats, to OUT/sweep.csv, and the FT delay against compression rate
// and against frame rate, one line per threading mode, to OUT/fig8_*.svg and OUT/fig9_*.svg.
// Every point's profile is loaded first, so a bad key or value stops the sweep before any run.
//
//   tele-sweep --profile sweep-paper --out out/sweep-paper
//   tele-sweep --grid threading.mode=single,multi --grid video.fps=2,5 --duration 5 --out out/s
//   tele-sweep --profile sweep-paper --dry-run
#include <filesystem>
#include <iostream>
#include <thread>

#include "tele/config/cli.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/threads/realtime.hpp"
#include "tele/threads/signals.hpp"
#include "tele/tools/demo_runner.hpp"
#include "tele/tools/report_text.hpp"
#include "tele/tools/svg_plot.hpp"
#include "tele/tools/sweep_figures.hpp"
#include "tele/tools/sweep_grid.hpp"
#include "tele/tools/sweep_table.hpp"

namespace fs = std::filesystem;
namespace sw = tele::sweep;
namespace tt = tele::tools;
using tt::clockText;
using tt::fixed;
using tt::isoNow;
using tt::kRunOverhead_s;

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{
      "tele-sweep: runs tele-demo sessions over a grid of profile settings and writes "
      "sweep.csv and the paper's Figures 8 and 9 (FT delay vs compression rate and vs "
      "frame rate) as SVG",
      "tele-sweep"};
  tele::CommonArgs args;
  tele::addCommonOptions(app, args);
  // A sweep writes its own files under --out; one metrics file would mean nothing here.
  app.remove_option(app.get_option("--metrics-out"));
  app.get_option("--duration")->description("Seconds per run (default: sweep.duration_s)");
  std::vector<std::string> grid;
  int repeats = 0;
  std::string out = "out/sweep";
  bool dry_run = false;
  app.add_option("--grid", grid,
                 "An axis key=v1,v2,... over any profile key (repeatable); replaces the "
                 "profile's sweep.grid axis of that key; resolution=WxH,... sets video.width "
                 "and video.height")
      ->take_all()
      ->allow_extra_args(false);
  app.add_option("--repeats", repeats, "Sessions per point (default: sweep.repeats)");
  app.add_option("--out", out, "Directory for sweep.csv, the figures, sweep.json and runs/")
      ->capture_default_str();
  app.add_flag("--dry-run", dry_run, "Print the points and the estimated time, run nothing");

  return tele::runMain(argc, argv, app, [&] {
    // Everything is checked before the first run: settings, axes, and every point's profile.
    const tele::Profile base = args.load();
    if (args.print_profile) {
      std::cout << tele::dumpProfile(base);
      return 0;
    }
    const double duration_s =
        app.get_option("--duration")->count() > 0 ? args.duration_s : base.sweep.duration_s;
    if (duration_s < 0.5) {
      throw tele::ConfigError("--duration must be at least 0.5 s per run (got " +
                              fixed(duration_s, 2) + ")");
    }
    if (app.get_option("--repeats")->count() == 0) repeats = base.sweep.repeats;
    if (repeats < 1 || repeats > 1000) {
      throw tele::ConfigError("--repeats must be 1..1000 (got " + std::to_string(repeats) + ")");
    }
    const std::vector<sw::Axis> axes =
        sw::mergeAxes(sw::parseAxes(base.sweep.grid, base.profile.source + " sweep.grid"),
                      sw::parseAxes(grid, "--grid"));
    const std::vector<sw::Point> points = sw::expandGrid(axes);
    // --set and --threading for every run; each point's axes follow, so they win.
    const std::vector<std::string> base_sets = args.overrides();
    std::vector<tele::Profile> profiles;
    for (const auto& pt : points) {
      try {
        profiles.push_back(tele::loadProfile(args.profile, pt.overrides(base_sets)));
      } catch (const tele::ConfigError& e) {
        throw tele::ConfigError("grid point " + std::to_string(pt.index + 1) + "/" +
                                std::to_string(points.size()) + " (" + pt.describe() +
                                "): " + e.what());
      }
    }

    // The plan, and for a dry run nothing more.
    const size_t total_runs = points.size() * static_cast<size_t>(repeats);
    const double estimate_s = static_cast<double>(total_runs) * (duration_s + kRunOverhead_s);
    std::cout << "tele-sweep: profile " << base.profile.name << " (" << base.profile.source << "), "
              << axes.size() << (axes.size() == 1 ? " axis, " : " axes, ") << points.size()
              << " points x " << repeats << (repeats == 1 ? " repeat" : " repeats") << " x "
              << fixed(duration_s, 1) << " s = " << total_runs << " runs, about "
              << clockText(estimate_s) << "; results in " << out << std::endl;
    if (dry_run) {
      for (const auto& pt : points) std::cout << "  " << pt.name() << "  " << pt.describe() << "\n";
      std::cout << "estimated total: " << total_runs << " runs x (" << fixed(duration_s, 1)
                << " s + ~" << fixed(kRunOverhead_s, 1)
                << " s start and stop) = " << clockText(estimate_s) << " (dry run: nothing started)"
                << std::endl;
      return 0;
    }

    const fs::path demo = tt::findDemo();
    const fs::path out_dir(out);
    fs::create_directories(out_dir / "runs");
    const std::vector<std::string> columns = sw::csvColumns(axes);
    std::vector<sw::Row> rows;

    // The sweep's metadata, written first and again at the end with its outcome.
    nlohmann::json meta = {{"tool", "tele-sweep"},
                           {"profile", args.profile},
                           {"profile_source", base.profile.source},
                           {"sets", base_sets},
                           {"duration_s", duration_s},
                           {"repeats", repeats},
                           {"started", isoNow()},
                           {"finished", nullptr},
                           {"status", "running"},
                           {"tele_demo", demo.string()},
                           {"host",
                            {{"name", tt::hostName()},
                             {"cpus", std::thread::hardware_concurrency()},
                             {"cpus_allowed", tele::onlineCpus().size()}}}};
    meta["grid"] = nlohmann::json::array();
    for (const auto& a : axes) meta["grid"].push_back({{"key", a.key}, {"values", a.values}});
    meta["points"] = nlohmann::json::array();
    for (const auto& pt : points) {
      nlohmann::json j = {{"name", pt.name()}, {"overrides", pt.overrides({})}};
      for (const auto& [k, v] : pt.coords) j["coords"][k] = v;
      for (int r = 0; r < repeats; ++r)
        j["runs"].push_back("runs/" + pt.name() + "_r" + std::to_string(r));
      meta["points"].push_back(j);
    }
    const std::string meta_path = (out_dir / "sweep.json").string();
    tele::writeJsonFile(meta_path, meta);

    // The table and both figures after every point, so a long sweep can be watched.
    auto writeOutputs = [&] {
      tt::writeText(out_dir / "sweep.csv", sw::renderCsv(rows, columns));
      tt::writeText(out_dir / "fig8_ft_delay_vs_compression.svg",
                    tt::renderSvg(sw::ftDelayFigure(rows, axes, sw::fig8Spec())));
      tt::writeText(out_dir / "fig9_ft_delay_vs_fps.svg",
                    tt::renderSvg(sw::ftDelayFigure(rows, axes, sw::fig9Spec())));
    };
    auto finish = [&](const std::string& status) {
      writeOutputs();
      meta["finished"] = isoNow();
      meta["status"] = status;
      tele::writeJsonFile(meta_path, meta);
    };

    const int64_t t_start = tele::nowNs();
    size_t done = 0;
    for (const auto& pt : points) {
      const tele::Profile& p = profiles[pt.index];
      std::vector<sw::RunMetrics> runs;
      for (int r = 0; r < repeats; ++r) {
        const std::string run_name = pt.name() + "_r" + std::to_string(r);
        const fs::path dir = out_dir / "runs" / run_name;
        const tt::DemoResult res = tt::runDemoSession(
            demo, {args.profile, pt.overrides(base_sets), duration_s, dir, p.link.enabled, {}},
            stop);

        // A stop signal ends the sweep with what it has; a failed run ends it with its log.
        if (res.interrupted) {
          finish("interrupted");
          throw tele::Error("interrupted by signal " + std::to_string(stop.signal()) + " after " +
                            std::to_string(done) + " of " + std::to_string(total_runs) +
                            " runs; partial results in " + out);
        }
        if (!res.failure.empty()) {
          finish("failed: run " + run_name);
          throw tele::Error("run " + run_name + " (" + pt.describe() + ") failed: " + res.failure +
                            "; log: " + res.log.string());
        }
        runs.push_back(sw::readRunMetrics(res.master, res.slave));

        // Progress: this run's FT delay, and the time left at the mean pace so far.
        ++done;
        const double elapsed_s = tele::nsToS(tele::nowNs() - t_start);
        const double eta_s =
            elapsed_s / static_cast<double>(done) * static_cast<double>(total_runs - done);
        const auto& m = runs.back().values;
        std::cout << "[" << done << "/" << total_runs << "] " << run_name << ": FT delay p50 "
                  << fixed(m.at("ft_delay_ms_p50"), 3) << " ms, p99 "
                  << fixed(m.at("ft_delay_ms_p99"), 3) << " ms; run " << fixed(res.wall_s, 1)
                  << " s, elapsed " << clockText(elapsed_s) << ", ETA " << clockText(eta_s)
                  << std::endl;
      }
      rows.push_back(sw::makeRow(pt, p, runs));
      writeOutputs();
    }
    finish("complete");
    std::cout << "tele-sweep: " << total_runs << " runs in "
              << clockText(tele::nsToS(tele::nowNs() - t_start)) << "; wrote "
              << (out_dir / "sweep.csv").string() << ", "
              << (out_dir / "fig8_ft_delay_vs_compression.svg").string() << ", "
              << (out_dir / "fig9_ft_delay_vs_fps.svg").string() << std::endl;
    return 0;
  });
}
