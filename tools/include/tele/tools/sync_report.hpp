// The report of tele-sync-experiment (the paper's sections 4.2/4.3, issue 4): which tele-demo
// sessions to run per sync.mode, what each session's master.json "sync" object says, and the
// files made from them: sync_modes.csv (one row per session), sync_motions.csv (one row per
// motion), summary.md (per-mode medians, the off/predictive ratios, the online model's
// convergence) and three SVG figures. Process running lives in the tool; everything here is
// plain data in, text out, so that tests/tools can feed it synthetic metrics.
//
//   auto plan = tele::syncexp::planSessions({modes, repeats, user_sets, true, profile_model});
//   std::vector<tele::syncexp::SessionResult> results;
//   results.push_back(tele::syncexp::readSession(plan[0].mode, plan[0].repeat, master_json));
//   std::string csv = tele::syncexp::sessionsCsv(results);
//   std::string svg = tele::tools::renderSvg(tele::syncexp::arrivalFigure(results));
//
// A key missing from master.json reads as NaN and prints as an empty CSV cell. Not real-time.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "tele/core/motion_model.hpp"
#include "tele/tools/svg_plot.hpp"

namespace tele::syncexp {

// The sync.mode values, in the order the experiment runs them by default.
const std::vector<std::string>& syncModes();
// The mode column of the online run: blocking, with the model started wrong.
inline constexpr const char* kOnlineMode = "blocking-online";
// Within this fraction of the arm's true a and b, the online model counts as converged.
inline constexpr double kConvergedTolerance = 0.05;

// "off,predictive" as {"off", "predictive"}. Throws tele::ConfigError naming --modes for an
// empty list or item, an unknown mode, or a mode given twice.
std::vector<std::string> parseModes(const std::string& list);

// One tele-demo session to run.
struct SessionPlan {
  std::string mode;               // a sync.mode, or kOnlineMode
  int repeat = 0;                 // 0-based
  std::vector<std::string> sets;  // its --set's, in order (a later one wins)
  // Its run directory's name: MODE_rR.
  [[nodiscard]] std::string name() const;
};

struct PlanOptions {
  std::vector<std::string> modes;      // parseModes
  int repeats = 1;                     // sessions per mode
  std::vector<std::string> user_sets;  // the user's --set's
  bool online_run = true;              // add the kOnlineMode session
  MotionModel profile_model;           // the model the profile's master starts from
};

// Every session, mode by mode, repeat by repeat: sync.mode=MODE, operator.repeat=false,
// operator.seed=1+R, then the user's sets. Then, with online_run, one blocking session with
// operator.seed=1 and the user's sets, followed by sync.model_file= (no file),
// sync.model_a_s_per_mm and sync.model_b_s at twice profile_model's, and sync.online=true.
std::vector<SessionPlan> planSessions(const PlanOptions& o);

// One motion of master.json's sync.motions. NaN for a null or missing value.
struct Motion {
  int index = 0;  // 1-based, in the order master.json lists them
  double seq = 0, L_mm = 0, Tro_pred_s = 0, Tro_s = 0, Ttr_pred_ms = 0, Ttr_ms = 0, Tvr_s = 0,
         t_s = 0, arrival_error_ms = 0, model_a_s_per_mm = 0, model_b_s = 0;
};

// What one session measured.
struct SessionResult {
  std::string mode;  // as planned (kOnlineMode for the online run)
  int repeat = 0;
  // sync_modes.csv's numeric columns, and initial_a_s_per_mm, initial_b_s, model_updates,
  // motions_stopped, commands_changed, vr_too_slow; NaN when master.json lacks one.
  std::map<std::string, double> values;
  std::vector<Motion> motions;

  // The value `name`, or NaN.
  [[nodiscard]] double value(const std::string& name) const;
};

// Why `master` is not a session of sync.mode `sync_mode`: no "sync" object, or another mode.
// Empty when it is.
std::string checkSyncMetrics(const nlohmann::json& master, const std::string& sync_mode);

// The session's figures from its master.json. Never throws on a missing or mistyped key.
SessionResult readSession(const std::string& mode, int repeat, const nlohmann::json& master);

// sync_modes.csv's header: mode, repeat, then the numeric columns.
const std::vector<std::string>& sessionColumns();
// sync_motions.csv's header: mode, repeat, index, then the motion's values.
const std::vector<std::string>& motionColumns();
// sync_modes.csv: the header, then one line per session, in order.
std::string sessionsCsv(const std::vector<SessionResult>& sessions);
// sync_motions.csv: the header, then one line per motion of every session, in order.
std::string motionsCsv(const std::vector<SessionResult>& sessions);

// The median of `name` over the sessions of `mode` (its repeats); NaN when there is none.
double modeMedian(const std::vector<SessionResult>& sessions, const std::string& mode,
                  const std::string& name);

// Issue 4's comparisons, from the medians over repeats. NaN when a mode is missing or the
// divisor is not positive.
struct Comparison {
  double discrepancy_p95_off_over_predictive = 0;  // target: >= 5
  double task_time_predictive_over_off = 0;        // target: <= 1.10
};
Comparison compareModes(const std::vector<SessionResult>& sessions);

// The first motion index (1-based) from which on every motion's model a and b are both within
// `tolerance` of `truth`'s; nullopt when the last motion's is not (or there is no motion).
std::optional<int> convergenceIndex(const std::vector<Motion>& motions, const MotionModel& truth,
                                    double tolerance = kConvergedTolerance);

// The experiment as the report describes it.
struct ReportInfo {
  std::string profile;  // name, and where it came from
  double duration_s = 0;
  int repeats = 1;
  std::vector<std::string> modes;
  std::vector<std::string> user_sets;
  MotionModel arm;           // the simulated arm's true model (arm.motion_*)
  MotionModel online_start;  // the online run's starting model (twice the profile's)
  bool online_run = true;
};

// summary.md: the settings, a table with a row per mode (medians over repeats) of discrepancy
// mean/p95/max, arrival error p95, task time, commands refused and mis-operations, the two
// comparisons and the blocking arrival error against issue 4's targets, and the online run's
// convergence.
std::string summaryMarkdown(const std::vector<SessionResult>& sessions, const ReportInfo& info);

// Arrival error (ms) against motion index, one series per mode (its first repeat; not the
// online run), with a reference line at 0.
tools::Plot arrivalFigure(const std::vector<SessionResult>& sessions);
// The online run's a/a_true and b/b_true against motion index (0: the starting model), with a
// reference line at 1 and the ±5 % band.
tools::Plot modelFigure(const std::vector<SessionResult>& sessions, const MotionModel& arm);
// Discrepancy p95 and mean (medians over repeats) at x = 1, 2, ... for `modes` in order.
tools::Plot discrepancyFigure(const std::vector<SessionResult>& sessions,
                              const std::vector<std::string>& modes);

// The results for experiment.json: every session's figures and motion count, the per-mode
// medians, the comparisons, and the online run's convergence.
nlohmann::json resultsJson(const std::vector<SessionResult>& sessions, const ReportInfo& info);

}  // namespace tele::syncexp
