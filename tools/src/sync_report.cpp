#include "tele/tools/sync_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>

#include "tele/core/error.hpp"
#include "tele/tools/table.hpp"

namespace tele::syncexp {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Issue 4's figures to reach.
constexpr double kDiscrepancyRatioTarget = 5.0;
constexpr double kTaskTimeRatioTarget = 1.10;
constexpr double kBlockingArrivalTarget_ms = 30.0;
constexpr int kConvergedByMotion = 20;

// Where each session figure lives in master.json's "sync" object.
struct ValuePath {
  const char* name;
  std::vector<const char*> path;
};
// The numeric columns of sync_modes.csv, in order.
const std::vector<ValuePath>& csvValues() {
  static const std::vector<ValuePath> kValues = {
      {"discrepancy_mm_mean", {"discrepancy_mm", "mean"}},
      {"discrepancy_mm_p95", {"discrepancy_mm_p95"}},
      {"discrepancy_mm_max", {"discrepancy_mm", "max"}},
      {"arrival_error_ms_p95", {"arrival_error_ms_p95"}},
      {"arrival_error_ms_mean_signed", {"arrival_error_ms", "mean_signed"}},
      {"task_time_s", {"task_time_s"}},
      {"commands_refused", {"commands_refused"}},
      {"mis_operations", {"mis_operations"}},
      {"mis_operation_fraction", {"mis_operation_fraction"}},
      {"motions_completed", {"motions_completed"}},
      {"blocking_timeouts", {"blocking_timeouts"}},
      {"model_a_s_per_mm", {"model", "a_s_per_mm"}},
      {"model_b_s", {"model", "b_s"}},
  };
  return kValues;
}
// Figures kept for the report and experiment.json but not in the CSV.
const std::vector<ValuePath>& extraValues() {
  static const std::vector<ValuePath> kValues = {
      {"initial_a_s_per_mm", {"model", "initial_a_s_per_mm"}},
      {"initial_b_s", {"model", "initial_b_s"}},
      {"model_updates", {"model", "updates"}},
      {"motions_stopped", {"motions_stopped"}},
      {"commands_changed", {"commands_changed"}},
      {"vr_too_slow", {"vr_too_slow"}},
  };
  return kValues;
}

// A motion's values, by sync_motions.csv column (after mode, repeat, index).
struct MotionField {
  const char* name;
  double Motion::*member;
};
const std::vector<MotionField>& motionFields() {
  static const std::vector<MotionField> kFields = {
      {"seq", &Motion::seq},
      {"L_mm", &Motion::L_mm},
      {"Tro_pred_s", &Motion::Tro_pred_s},
      {"Tro_s", &Motion::Tro_s},
      {"Ttr_pred_ms", &Motion::Ttr_pred_ms},
      {"Ttr_ms", &Motion::Ttr_ms},
      {"Tvr_s", &Motion::Tvr_s},
      {"t_s", &Motion::t_s},
      {"arrival_error_ms", &Motion::arrival_error_ms},
      {"model_a_s_per_mm", &Motion::model_a_s_per_mm},
      {"model_b_s", &Motion::model_b_s},
  };
  return kFields;
}

// The number at `path` under `j`; NaN when any step is missing or it is not a number.
double numberAt(const nlohmann::json& j, const std::vector<const char*>& path) {
  const nlohmann::json* node = &j;
  for (const char* key : path) {
    if (!node->is_object()) return kNaN;
    const auto it = node->find(key);
    if (it == node->end()) return kNaN;
    node = &*it;
  }
  return node->is_number() ? node->get<double>() : kNaN;
}

// `v` with `decimals` decimals, or "n/a" when not finite.
std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// A setting's value that reads back as the same double, in as few digits as that takes.
std::string exactText(double v) {
  std::string text;
  for (int digits = 15; digits <= 17; ++digits) {
    std::ostringstream os;
    os.precision(digits);
    os << v;
    text = os.str();
    if (std::stod(text) == v) break;
  }
  return text;
}

// A ratio of medians, NaN unless both are finite and the divisor is positive.
double ratio(double num, double den) {
  return std::isfinite(num) && std::isfinite(den) && den > 0 ? num / den : kNaN;
}

// A median count: whole when it is, else one decimal (the mean of the two middle repeats).
std::string countText(double v) {
  if (!std::isfinite(v)) return "n/a";
  return fixed(v, v == std::floor(v) ? 0 : 1);
}

std::string verdict(bool known, bool met) {
  if (!known) return "n/a";
  return met ? "met" : "not met";
}

const char* modeColor(const std::string& mode) {
  if (mode == "off") return "#b2182b";
  if (mode == "blocking") return "#1b7837";
  if (mode == "predictive") return "#2166ac";
  if (mode == kOnlineMode) return "#762a83";
  return "#555555";
}

// The online run, or null.
const SessionResult* onlineSession(const std::vector<SessionResult>& sessions) {
  for (const auto& s : sessions) {
    if (s.mode == kOnlineMode) return &s;
  }
  return nullptr;
}

// The modes among `sessions`, in order of first appearance.
std::vector<std::string> sessionModes(const std::vector<SessionResult>& sessions) {
  std::vector<std::string> modes;
  for (const auto& s : sessions) {
    if (std::find(modes.begin(), modes.end(), s.mode) == modes.end()) modes.push_back(s.mode);
  }
  return modes;
}

std::string joined(const std::vector<std::string>& v, const std::string& sep) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

}  // namespace

const std::vector<std::string>& syncModes() {
  static const std::vector<std::string> kModes = {"off", "blocking", "predictive"};
  return kModes;
}

std::vector<std::string> parseModes(const std::string& list) {
  std::vector<std::string> modes;
  std::stringstream ss(list);
  for (std::string m; std::getline(ss, m, ',');) {
    if (m.empty()) throw ConfigError("--modes " + list + ": an empty mode");
    if (std::find(syncModes().begin(), syncModes().end(), m) == syncModes().end()) {
      throw ConfigError("--modes " + list + ": unknown mode '" + m + "' (expected " +
                        joined(syncModes(), ", ") + ")");
    }
    if (std::find(modes.begin(), modes.end(), m) != modes.end()) {
      throw ConfigError("--modes " + list + ": mode '" + m + "' given twice");
    }
    modes.push_back(m);
  }
  // getline drops a trailing empty item and yields nothing for "".
  if (modes.empty() || list.back() == ',') {
    throw ConfigError("--modes '" + list + "': expected a list such as off,blocking,predictive");
  }
  return modes;
}

std::string SessionPlan::name() const {
  return mode + "_r" + std::to_string(repeat);
}

std::vector<SessionPlan> planSessions(const PlanOptions& o) {
  std::vector<SessionPlan> plan;
  // The same scripted task per repeat in every mode: the seed follows the repeat.
  for (const auto& mode : o.modes) {
    for (int r = 0; r < o.repeats; ++r) {
      SessionPlan s{
          mode,
          r,
          {"sync.mode=" + mode, "operator.repeat=false", "operator.seed=" + std::to_string(1 + r)}};
      s.sets.insert(s.sets.end(), o.user_sets.begin(), o.user_sets.end());
      plan.push_back(std::move(s));
    }
  }
  // The online run's wrong start comes after the user's sets, which it is computed from, and
  // drops any model file, which would replace it.
  if (o.online_run) {
    SessionPlan s{
        kOnlineMode, 0, {"sync.mode=blocking", "operator.repeat=false", "operator.seed=1"}};
    s.sets.insert(s.sets.end(), o.user_sets.begin(), o.user_sets.end());
    s.sets.insert(
        s.sets.end(),
        {"sync.model_file=", "sync.model_a_s_per_mm=" + exactText(2 * o.profile_model.a_s_per_mm),
         "sync.model_b_s=" + exactText(2 * o.profile_model.b_s), "sync.online=true"});
    plan.push_back(std::move(s));
  }
  return plan;
}

double SessionResult::value(const std::string& name) const {
  const auto it = values.find(name);
  return it == values.end() ? kNaN : it->second;
}

std::string checkSyncMetrics(const nlohmann::json& master, const std::string& sync_mode) {
  const auto it = master.is_object() ? master.find("sync") : master.end();
  if (!master.is_object() || it == master.end() || !it->is_object()) {
    return "master.json has no \"sync\" object (a tele-demo without the VR synchronisation?)";
  }
  const auto mode = it->find("mode");
  const std::string got = mode != it->end() && mode->is_string() ? mode->get<std::string>() : "";
  if (got != sync_mode) {
    return "master.json says sync.mode '" + got + "', expected '" + sync_mode + "'";
  }
  return "";
}

SessionResult readSession(const std::string& mode, int repeat, const nlohmann::json& master) {
  SessionResult s;
  s.mode = mode;
  s.repeat = repeat;
  static const nlohmann::json kEmpty = nlohmann::json::object();
  const nlohmann::json& sync =
      master.is_object() && master.contains("sync") ? master.at("sync") : kEmpty;
  for (const auto* list : {&csvValues(), &extraValues()}) {
    for (const auto& v : *list) s.values[v.name] = numberAt(sync, v.path);
  }
  // Motions in the order the master recorded them; a null (unmatched) value reads as NaN.
  const auto motions = sync.is_object() ? sync.find("motions") : sync.end();
  if (sync.is_object() && motions != sync.end() && motions->is_array()) {
    for (const auto& m : *motions) {
      Motion mo;
      mo.index = static_cast<int>(s.motions.size()) + 1;
      for (const auto& f : motionFields()) mo.*f.member = numberAt(m, {f.name});
      s.motions.push_back(mo);
    }
  }
  return s;
}

const std::vector<std::string>& sessionColumns() {
  static const std::vector<std::string> kColumns = [] {
    std::vector<std::string> c = {"mode", "repeat"};
    for (const auto& v : csvValues()) c.emplace_back(v.name);
    return c;
  }();
  return kColumns;
}

const std::vector<std::string>& motionColumns() {
  static const std::vector<std::string> kColumns = [] {
    std::vector<std::string> c = {"mode", "repeat", "index"};
    for (const auto& f : motionFields()) c.emplace_back(f.name);
    return c;
  }();
  return kColumns;
}

std::string sessionsCsv(const std::vector<SessionResult>& sessions) {
  std::string out = tools::csvLine(sessionColumns());
  for (const auto& s : sessions) {
    std::vector<std::string> fields = {s.mode, std::to_string(s.repeat)};
    for (const auto& v : csvValues()) fields.push_back(tools::csvNumber(s.value(v.name)));
    out += tools::csvLine(fields);
  }
  return out;
}

std::string motionsCsv(const std::vector<SessionResult>& sessions) {
  std::string out = tools::csvLine(motionColumns());
  for (const auto& s : sessions) {
    for (const auto& m : s.motions) {
      std::vector<std::string> fields = {s.mode, std::to_string(s.repeat), std::to_string(m.index)};
      for (const auto& f : motionFields()) fields.push_back(tools::csvNumber(m.*f.member));
      out += tools::csvLine(fields);
    }
  }
  return out;
}

double modeMedian(const std::vector<SessionResult>& sessions, const std::string& mode,
                  const std::string& name) {
  std::vector<double> v;
  for (const auto& s : sessions) {
    if (s.mode == mode) v.push_back(s.value(name));
  }
  return tools::median(std::move(v));
}

Comparison compareModes(const std::vector<SessionResult>& sessions) {
  Comparison c;
  c.discrepancy_p95_off_over_predictive =
      ratio(modeMedian(sessions, "off", "discrepancy_mm_p95"),
            modeMedian(sessions, "predictive", "discrepancy_mm_p95"));
  c.task_time_predictive_over_off = ratio(modeMedian(sessions, "predictive", "task_time_s"),
                                          modeMedian(sessions, "off", "task_time_s"));
  return c;
}

std::optional<int> convergenceIndex(const std::vector<Motion>& motions, const MotionModel& truth,
                                    double tolerance) {
  // NaN fails both comparisons, so a motion without a model breaks the run of good ones.
  auto within = [&](const Motion& m) {
    return std::abs(m.model_a_s_per_mm / truth.a_s_per_mm - 1.0) <= tolerance &&
           std::abs(m.model_b_s / truth.b_s - 1.0) <= tolerance;
  };
  // Walk back from the last motion while the model stays within the band.
  std::optional<int> first;
  for (auto it = motions.rbegin(); it != motions.rend() && within(*it); ++it) first = it->index;
  return first;
}

std::string summaryMarkdown(const std::vector<SessionResult>& sessions, const ReportInfo& info) {
  std::ostringstream md;
  md << "# Synchronisation experiment\n\n"
     << "`tele-sync-experiment`: the paper's sections 4.2/4.3 (a synchronised against an "
        "unsynchronised VR display while the arm is operated continuously), issue 4.\n\n"
     << "- profile: " << info.profile << "\n"
     << "- sessions of " << fixed(info.duration_s, 1) << " s, " << info.repeats
     << (info.repeats == 1 ? " repeat" : " repeats")
     << " per mode; modes: " << joined(info.modes, ", ")
     << (info.online_run ? ", and the online-model run" : "") << "\n"
     << "- each session: `sync.mode=MODE operator.repeat=false operator.seed=1+R`, then "
     << (info.user_sets.empty() ? "no other settings" : "`" + joined(info.user_sets, " ") + "`")
     << "\n\n";

  // One row per mode, medians over its repeats.
  md << "## Per mode (medians over the repeats)\n\n"
     << "Discrepancy: |real hand - displayed hand| at each arm state the slave reports, the "
        "display "
        "as shown at that instant. Arrival error: the VR arm's arrival at a motion's target minus "
        "the real arm's (p95 of its magnitude). Task time: first command to the last motion's "
        "end. Mis-operations: commands sent while the display was more than sync.misop_mm off.\n\n"
     << "| mode | sessions | discrepancy mean [mm] | discrepancy p95 [mm] | discrepancy max [mm] "
        "| arrival error p95 [ms] | task time [s] | commands refused | mis-operations |\n"
     << "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  for (const auto& mode : sessionModes(sessions)) {
    const auto med = [&](const char* name) { return modeMedian(sessions, mode, name); };
    const auto n = std::count_if(sessions.begin(), sessions.end(),
                                 [&](const SessionResult& s) { return s.mode == mode; });
    md << "| " << mode << " | " << n << " | " << fixed(med("discrepancy_mm_mean"), 2) << " | "
       << fixed(med("discrepancy_mm_p95"), 2) << " | " << fixed(med("discrepancy_mm_max"), 2)
       << " | " << fixed(med("arrival_error_ms_p95"), 1) << " | " << fixed(med("task_time_s"), 2)
       << " | " << countText(med("commands_refused")) << " | " << countText(med("mis_operations"))
       << " |\n";
  }

  // Issue 4's figures to reach, each with what this run measured.
  const Comparison c = compareModes(sessions);
  const double blocking_ms = modeMedian(sessions, "blocking", "arrival_error_ms_p95");
  const SessionResult* online = onlineSession(sessions);
  // 0: never converged (motion indices start at 1); a plain int keeps GCC's
  // -Wmaybe-uninitialized quiet, which misreads the optional here.
  const int converged = online ? convergenceIndex(online->motions, info.arm).value_or(0) : 0;
  const double d = c.discrepancy_p95_off_over_predictive;
  const double t = c.task_time_predictive_over_off;
  md << "\n## Against issue 4's figures\n\n"
     << "| figure | measured | target | |\n| --- | ---: | --- | --- |\n"
     << "| discrepancy p95, off / predictive | " << fixed(d, 2) << (std::isfinite(d) ? "x" : "")
     << " | at least " << fixed(kDiscrepancyRatioTarget, 0) << "x | "
     << verdict(std::isfinite(d), d >= kDiscrepancyRatioTarget) << " |\n"
     << "| task time, predictive / off | " << fixed(t, 3) << " | at most "
     << fixed(kTaskTimeRatioTarget, 2) << " | "
     << verdict(std::isfinite(t), t <= kTaskTimeRatioTarget) << " |\n"
     << "| blocking: arrival error p95 | "
     << (std::isfinite(blocking_ms) ? fixed(blocking_ms, 1) + " ms" : "n/a") << " | at most "
     << fixed(kBlockingArrivalTarget_ms, 0) << " ms | "
     << verdict(std::isfinite(blocking_ms), blocking_ms <= kBlockingArrivalTarget_ms) << " |\n"
     << "| online model: a and b within 5 % from motion | "
     << (online ? (converged > 0 ? std::to_string(converged) : std::string("never")) : "n/a")
     << " | by motion " << kConvergedByMotion << " | "
     << verdict(online != nullptr, converged > 0 && converged <= kConvergedByMotion) << " |\n";

  // How the online model got there.
  md << "\n## Online model (recursive least squares)\n\n";
  if (!online) {
    md << "Not run (`--no-online-run`).\n";
  } else {
    const double a = online->value("model_a_s_per_mm");
    const double b = online->value("model_b_s");
    md << "A blocking session with `sync.online=true`, the model started at a = "
       << fixed(info.online_start.a_s_per_mm, 6) << " s/mm, b = " << fixed(info.online_start.b_s, 4)
       << " s (twice the profile's). The simulated arm's true model (arm.motion_a_s_per_mm, "
          "arm.motion_b_s): a = "
       << fixed(info.arm.a_s_per_mm, 6) << " s/mm, b = " << fixed(info.arm.b_s, 4) << " s.\n\n"
       << "After " << online->motions.size() << " motions ("
       << countText(online->value("model_updates")) << " model updates): a = " << fixed(a, 6)
       << " s/mm (" << fixed(a / info.arm.a_s_per_mm, 3) << " of true), b = " << fixed(b, 4)
       << " s (" << fixed(b / info.arm.b_s, 3) << " of true). ";
    if (converged > 0) {
      md << "Both stay within 5 % of the true values from motion " << converged << " on.\n";
    } else {
      md << "They are not both within 5 % of the true values by the last motion.\n";
    }
  }

  md << "\n## Files\n\n"
     << "- `sync_modes.csv`: one row per session; `sync_motions.csv`: one row per motion of "
        "every session (an empty arrival error: the VR arm's arrival was not matched)\n"
     << "- `fig_sync_arrival.svg`: arrival error per motion, first repeat of each mode\n"
     << "- `fig_sync_model.svg`: the online run's a/a_true and b/b_true per motion\n"
     << "- `fig_sync_discrepancy.svg`: discrepancy p95 and mean per mode\n"
     << "- `experiment.json`: the settings and every session's figures; `runs/MODE_rR/`: each "
        "session's metrics and logs\n";
  return md.str();
}

tools::Plot arrivalFigure(const std::vector<SessionResult>& sessions) {
  tools::Plot plot;
  plot.title = "Arrival error per motion (VR arrival - real arrival)";
  plot.x_label = "motion index";
  plot.y_label = "arrival error [ms]";
  for (const auto& s : sessions) {
    if (s.repeat != 0 || s.mode == kOnlineMode) continue;
    tools::Series series{s.mode, modeColor(s.mode), false, {}};
    for (const auto& m : s.motions) series.points.emplace_back(m.index, m.arrival_error_ms);
    plot.series.push_back(std::move(series));
  }
  plot.reference_y = 0.0;
  plot.reference_label = "VR and real arm arrive together";
  plot.notes = {"first repeat of each mode", "below 0: the VR arm arrives first",
                "unmatched arrivals are left out"};
  return plot;
}

tools::Plot modelFigure(const std::vector<SessionResult>& sessions, const MotionModel& arm) {
  tools::Plot plot;
  plot.title = "Online motion model from a wrong start (blocking, a and b doubled)";
  plot.x_label = "motion index (0: the starting model)";
  plot.y_label = "model / true value";
  const SessionResult* online = onlineSession(sessions);
  if (!online) {
    plot.notes = {"no online run"};
    return plot;
  }
  // The starting model at index 0, then the model after each motion.
  tools::Series a{"a / a_true", "#2166ac", false, {}};
  tools::Series b{"b / b_true", "#b2182b", false, {}};
  a.points.emplace_back(0, online->value("initial_a_s_per_mm") / arm.a_s_per_mm);
  b.points.emplace_back(0, online->value("initial_b_s") / arm.b_s);
  for (const auto& m : online->motions) {
    a.points.emplace_back(m.index, m.model_a_s_per_mm / arm.a_s_per_mm);
    b.points.emplace_back(m.index, m.model_b_s / arm.b_s);
  }
  const double x_end = online->motions.empty() ? 1.0 : online->motions.back().index;
  plot.series.push_back(std::move(a));
  plot.series.push_back(std::move(b));
  // The band as two thin dashed lines, so convergence can be read off the figure.
  plot.series.push_back({"±5 % band",
                         "#999999",
                         true,
                         {{0, 1 - kConvergedTolerance}, {x_end, 1 - kConvergedTolerance}}});
  plot.series.push_back(
      {"", "#999999", true, {{0, 1 + kConvergedTolerance}, {x_end, 1 + kConvergedTolerance}}});
  plot.reference_y = 1.0;
  plot.reference_label = "true value (arm.motion_*)";
  const std::optional<int> k = convergenceIndex(online->motions, arm);
  plot.notes = {
      "a_true = " + fixed(arm.a_s_per_mm, 6) + " s/mm, b_true = " + fixed(arm.b_s, 4) + " s",
      k ? "both within ±5 % from motion " + std::to_string(*k) + " on"
        : "not both within ±5 % by the last motion"};
  return plot;
}

tools::Plot discrepancyFigure(const std::vector<SessionResult>& sessions,
                              const std::vector<std::string>& modes) {
  tools::Plot plot;
  plot.title = "Displayed vs real hand discrepancy per sync.mode";

  plot.y_label = "discrepancy [mm]";
  tools::Series p95{"p95", "#2166ac", false, {}};
  tools::Series mean{"mean", "#2166ac", true, {}};
  std::string names;
  for (size_t i = 0; i < modes.size(); ++i) {
    const double x = static_cast<double>(i + 1);
    p95.points.emplace_back(x, modeMedian(sessions, modes[i], "discrepancy_mm_p95"));
    mean.points.emplace_back(x, modeMedian(sessions, modes[i], "discrepancy_mm_mean"));
    names += (i ? ", " : "") + std::to_string(i + 1) + " = " + modes[i];
  }
  plot.x_label = "mode: " + names;
  plot.series.push_back(std::move(p95));
  plot.series.push_back(std::move(mean));
  plot.notes = {"x: " + names, "medians over the repeats"};
  return plot;
}

nlohmann::json resultsJson(const std::vector<SessionResult>& sessions, const ReportInfo& info) {
  // Every figure as a number, or null where it is unknown (JSON has no NaN).
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
  nlohmann::json j;
  j["sessions"] = nlohmann::json::array();
  for (const auto& s : sessions) {
    nlohmann::json r = {{"name", SessionPlan{s.mode, s.repeat, {}}.name()},
                        {"mode", s.mode},
                        {"repeat", s.repeat},
                        {"motions", s.motions.size()}};
    for (const auto& [k, v] : s.values) r["values"][k] = num(v);
    j["sessions"].push_back(r);
  }
  for (const auto& mode : sessionModes(sessions)) {
    for (const auto& v : csvValues())
      j["modes"][mode][v.name] = num(modeMedian(sessions, mode, v.name));
  }
  const Comparison c = compareModes(sessions);
  j["comparison"] = {
      {"discrepancy_p95_off_over_predictive", num(c.discrepancy_p95_off_over_predictive)},
      {"task_time_predictive_over_off", num(c.task_time_predictive_over_off)}};
  j["arm_true_model"] = {{"a_s_per_mm", info.arm.a_s_per_mm}, {"b_s", info.arm.b_s}};
  if (const SessionResult* online = onlineSession(sessions)) {
    const std::optional<int> k = convergenceIndex(online->motions, info.arm);
    j["online"] = {
        {"start", {{"a_s_per_mm", info.online_start.a_s_per_mm}, {"b_s", info.online_start.b_s}}},
        {"final",
         {{"a_s_per_mm", num(online->value("model_a_s_per_mm"))},
          {"b_s", num(online->value("model_b_s"))}}},
        {"motions", online->motions.size()},
        {"tolerance", kConvergedTolerance},
        {"converged_from_motion", k ? nlohmann::json(*k) : nlohmann::json()}};
  } else {
    j["online"] = nullptr;
  }
  return j;
}

}  // namespace tele::syncexp
