// tele-sync-experiment: the paper's synchronisation experiment (its sections 4.2 and 4.3, issue
// 4), as a user runs it.
//
// For every sync.mode of --modes and every repeat R, runs one whole tele-demo session (slave,
// link emulator and master processes on loopback) of --duration seconds in which the scripted
// operator does its pick-and-place once (operator.repeat=false, operator.seed=1+R); then one
// more blocking session whose motion model starts at twice the profile's, to show the online
// recursive least squares converging to the simulated arm's true model. Writes OUT/sync_modes.csv,
// OUT/sync_motions.csv, OUT/summary.md, three SVG figures and OUT/experiment.json, all again after
// every session so that a long experiment can be watched. Every session's profile is loaded
// first, so a bad key or value stops the experiment before any run.
//
//   tele-sync-experiment --out out/sync
//   tele-sync-experiment --modes off,predictive --duration 40 --no-online-run --out out/s
//   tele-sync-experiment --repeats 3 --set link.delay_ms=20 --dry-run
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <thread>

#include "tele/config/cli.hpp"
#include "tele/config/motion_model_file.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/threads/realtime.hpp"
#include "tele/threads/signals.hpp"
#include "tele/tools/demo_runner.hpp"
#include "tele/tools/report_text.hpp"
#include "tele/tools/svg_plot.hpp"
#include "tele/tools/sync_report.hpp"

namespace fs = std::filesystem;
namespace tt = tele::tools;
namespace sx = tele::syncexp;
using tt::clockText;
using tt::fixed;

namespace {

constexpr double kDefaultDuration_s = 80.0;
constexpr double kMinDuration_s = 5.0;

// The model the profile's master starts from: its model file's when it names one.
tele::MotionModel profileModel(const tele::Profile& p) {
  if (!p.sync.model_file.empty()) return tele::readMotionModelFile(p.sync.model_file).fit.model;
  return {p.sync.model_a_s_per_mm, p.sync.model_b_s};
}

// The sync.mode a planned session runs (the online run is a blocking one).
std::string syncModeOf(const sx::SessionPlan& s) {
  return s.mode == sx::kOnlineMode ? "blocking" : s.mode;
}

}  // namespace

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{
      "tele-sync-experiment: runs tele-demo sessions per sync.mode (off, blocking, predictive) "
      "and one with the motion model started wrong, and writes sync_modes.csv, "
      "sync_motions.csv, summary.md and SVG figures of discrepancy, arrival error and the online "
      "model's convergence",
      "tele-sync-experiment"};
  tele::CommonArgs args;
  tele::addCommonOptions(app, args);
  // The experiment writes its own files under --out; one metrics file would mean nothing here.
  app.remove_option(app.get_option("--metrics-out"));
  app.get_option("--duration")->description("Seconds per session, at least 5 (default: 80)");
  std::string modes_text = "off,blocking,predictive";
  int repeats = 1;
  std::string out = "out/sync";
  bool no_online_run = false;
  bool dry_run = false;
  app.add_option("--modes", modes_text, "The sync.mode values to run, comma-separated")
      ->capture_default_str();
  app.add_option("--repeats", repeats, "Sessions per mode (operator.seed = 1 + repeat)")
      ->capture_default_str();
  app.add_option("--out", out,
                 "Directory for the CSVs, summary.md, the figures, experiment.json and runs/")
      ->capture_default_str();
  app.add_flag("--no-online-run", no_online_run,
               "Leave out the blocking session with the model started at twice the profile's");
  app.add_flag("--dry-run", dry_run, "Print the sessions and the estimated time, run nothing");

  return tele::runMain(argc, argv, app, [&] {
    // Everything is checked before the first run: arguments, settings, every session's profile.
    const tele::Profile base = args.load();
    if (args.print_profile) {
      std::cout << tele::dumpProfile(base);
      return 0;
    }
    const double duration_s =
        app.get_option("--duration")->count() > 0 ? args.duration_s : kDefaultDuration_s;
    if (!(duration_s >= kMinDuration_s)) {
      throw tele::ConfigError("--duration must be at least " + fixed(kMinDuration_s, 0) +
                              " s per session (got " + fixed(duration_s, 2) + ")");
    }
    if (repeats < 1 || repeats > 1000) {
      throw tele::ConfigError("--repeats must be 1..1000 (got " + std::to_string(repeats) + ")");
    }
    const std::vector<std::string> modes = sx::parseModes(modes_text);
    const std::vector<std::string> user_sets = args.overrides();
    // A --set of the mode would make every session run it, under the other modes' names.
    for (const auto& s : user_sets) {
      if (s.rfind("sync.mode=", 0) == 0) {
        throw tele::ConfigError("--set " + s + ": the modes come from --modes");
      }
    }
    const tele::MotionModel arm{base.arm.motion_a_s_per_mm, base.arm.motion_b_s};
    const tele::MotionModel start_model = profileModel(base);
    const std::vector<sx::SessionPlan> plan =
        sx::planSessions({modes, repeats, user_sets, !no_online_run, start_model});
    std::vector<tele::Profile> profiles;
    for (const auto& s : plan) {
      try {
        profiles.push_back(tele::loadProfile(args.profile, s.sets));
      } catch (const tele::ConfigError& e) {
        throw tele::ConfigError("session " + s.name() + ": " + e.what());
      }
    }
    const sx::ReportInfo info{base.profile.name + " (" + base.profile.source + ")",
                              duration_s,
                              repeats,
                              modes,
                              user_sets,
                              arm,
                              {2 * start_model.a_s_per_mm, 2 * start_model.b_s},
                              !no_online_run};

    // The plan, and for a dry run nothing more.
    const size_t total = plan.size();
    const double estimate_s = static_cast<double>(total) * (duration_s + tt::kRunOverhead_s);
    std::cout << "tele-sync-experiment: profile " << base.profile.name << " ("
              << base.profile.source << "), modes " << modes_text << " x " << repeats
              << (repeats == 1 ? " repeat" : " repeats")
              << (no_online_run ? "" : " + the online-model run") << " x " << fixed(duration_s, 1)
              << " s = " << total << " sessions, about " << clockText(estimate_s) << "; results in "
              << out << std::endl;
    if (dry_run) {
      for (const auto& s : plan) {
        std::cout << "  " << s.name() << " ";
        for (const auto& set : s.sets) std::cout << " --set " << set;
        std::cout << "\n";
      }
      std::cout << "estimated total: " << total << " sessions x (" << fixed(duration_s, 1)
                << " s + ~" << fixed(tt::kRunOverhead_s, 1)
                << " s start and stop) = " << clockText(estimate_s) << " (dry run: nothing started)"
                << std::endl;
      return 0;
    }

    const fs::path demo = tt::findDemo();
    const fs::path out_dir(out);
    fs::create_directories(out_dir / "runs");
    std::vector<sx::SessionResult> results;

    // The experiment's settings, written first and again after every session with its results.
    nlohmann::json meta = {
        {"tool", "tele-sync-experiment"},
        {"profile", args.profile},
        {"profile_source", base.profile.source},
        {"sets", user_sets},
        {"modes", modes},
        {"duration_s", duration_s},
        {"repeats", repeats},
        {"online_run", !no_online_run},
        {"arm_true_model", {{"a_s_per_mm", arm.a_s_per_mm}, {"b_s", arm.b_s}}},
        {"profile_model", {{"a_s_per_mm", start_model.a_s_per_mm}, {"b_s", start_model.b_s}}},
        {"started", tt::isoNow()},
        {"finished", nullptr},
        {"status", "running"},
        {"tele_demo", demo.string()},
        {"host",
         {{"name", tt::hostName()},
          {"cpus", std::thread::hardware_concurrency()},
          {"cpus_allowed", tele::onlineCpus().size()}}}};
    meta["sessions"] = nlohmann::json::array();
    for (const auto& s : plan) {
      meta["sessions"].push_back({{"name", s.name()},
                                  {"mode", s.mode},
                                  {"repeat", s.repeat},
                                  {"sets", s.sets},
                                  {"dir", "runs/" + s.name()}});
    }
    const std::string meta_path = (out_dir / "experiment.json").string();

    auto writeOutputs = [&] {
      tt::writeText(out_dir / "sync_modes.csv", sx::sessionsCsv(results));
      tt::writeText(out_dir / "sync_motions.csv", sx::motionsCsv(results));
      tt::writeText(out_dir / "summary.md", sx::summaryMarkdown(results, info));
      tt::writeText(out_dir / "fig_sync_arrival.svg", tt::renderSvg(sx::arrivalFigure(results)));
      tt::writeText(out_dir / "fig_sync_model.svg", tt::renderSvg(sx::modelFigure(results, arm)));
      tt::writeText(out_dir / "fig_sync_discrepancy.svg",
                    tt::renderSvg(sx::discrepancyFigure(results, modes)));
      meta["results"] = sx::resultsJson(results, info);
      tele::writeJsonFile(meta_path, meta);
    };
    auto finish = [&](const std::string& status) {
      meta["finished"] = tt::isoNow();
      meta["status"] = status;
      writeOutputs();
    };
    writeOutputs();

    const int64_t t_start = tele::nowNs();
    for (size_t i = 0; i < total; ++i) {
      const sx::SessionPlan& s = plan[i];
      const tt::DemoResult res = tt::runDemoSession(demo,
                                                    {args.profile,
                                                     s.sets,
                                                     duration_s,
                                                     out_dir / "runs" / s.name(),
                                                     profiles[i].link.enabled,
                                                     {}},
                                                    stop);

      // A stop signal ends the experiment with what it has; a failed session ends it with its log.
      if (res.interrupted) {
        finish("interrupted");
        throw tele::Error("interrupted by signal " + std::to_string(stop.signal()) + " after " +
                          std::to_string(i) + " of " + std::to_string(total) +
                          " sessions; partial results in " + out);
      }
      std::string why = res.failure;
      if (why.empty()) why = sx::checkSyncMetrics(res.master, syncModeOf(s));
      if (!why.empty()) {
        finish("failed: session " + s.name());
        throw tele::Error("session " + s.name() + " failed: " + why + "; log: " + res.log.string());
      }
      results.push_back(sx::readSession(s.mode, s.repeat, res.master));
      writeOutputs();

      // Progress: this session's headline figures, and the time left at the mean pace so far.
      const sx::SessionResult& r = results.back();
      const double elapsed_s = tele::nsToS(tele::nowNs() - t_start);
      const double eta_s =
          elapsed_s / static_cast<double>(i + 1) * static_cast<double>(total - i - 1);
      std::cout << "[" << i + 1 << "/" << total << "] " << s.name() << ": discrepancy p95 "
                << fixed(r.value("discrepancy_mm_p95"), 2) << " mm, arrival error p95 "
                << fixed(r.value("arrival_error_ms_p95"), 1) << " ms, task "
                << fixed(r.value("task_time_s"), 1) << " s, "
                << fixed(r.value("motions_completed"), 0) << " motions, refused "
                << fixed(r.value("commands_refused"), 0) << ", mis-operations "
                << fixed(r.value("mis_operations"), 0);
      if (s.mode == sx::kOnlineMode) {
        std::cout << ", model a " << fixed(r.value("model_a_s_per_mm") / arm.a_s_per_mm, 3) << " b "
                  << fixed(r.value("model_b_s") / arm.b_s, 3) << " of true";
      }
      std::cout << "; run " << fixed(res.wall_s, 1) << " s, elapsed " << clockText(elapsed_s)
                << ", ETA " << clockText(eta_s) << std::endl;
    }
    finish("complete");

    // The headline comparisons, as summary.md has them.
    const sx::Comparison c = sx::compareModes(results);
    std::cout << "tele-sync-experiment: " << total << " sessions in "
              << clockText(tele::nsToS(tele::nowNs() - t_start)) << "; discrepancy p95 off / "
              << "predictive " << fixed(c.discrepancy_p95_off_over_predictive, 2)
              << (std::isfinite(c.discrepancy_p95_off_over_predictive) ? "x" : "")
              << ", task time predictive / off " << fixed(c.task_time_predictive_over_off, 3);
    if (!no_online_run) {
      const std::optional<int> k = sx::convergenceIndex(results.back().motions, arm);
      std::cout << ", online model within 5 % from motion "
                << (k ? std::to_string(*k) : std::string("(never)"));
    }
    std::cout << "; wrote " << (out_dir / "summary.md").string() << ", sync_modes.csv, "
              << "sync_motions.csv, fig_sync_*.svg, experiment.json" << std::endl;
    return 0;
  });
}
