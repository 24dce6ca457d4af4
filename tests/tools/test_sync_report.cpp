// tele-sync-experiment's report (tools/src/sync_report.cpp): the sessions it plans and their
// overrides, master.json's "sync" object read into CSV rows, the per-mode medians and ratios,
// the online model's convergence index, summary.md and well-formed SVG figures, all from
// synthetic master.json objects.
#include <doctest/doctest.h>

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "tele/core/error.hpp"
#include "tele/tools/sync_report.hpp"
#include "tele/tools/table.hpp"
#include "xml_check.hpp"

using namespace tele::syncexp;
using tele::test::checkXml;
using tele::tools::parseCsvLine;

namespace {

// One motion of a synthetic session: its arrival error (NaN: unmatched) and the model after it.
struct M {
  double arrival_ms;
  double a;
  double b;
};

// A master.json as the engine writes it, with the figures a test varies.
nlohmann::json master(const std::string& mode, double disc_mean, double disc_p95, double task_s,
                      const std::vector<M>& motions = {}, double a0 = 0.022765,
                      double b0 = 0.457812) {
  nlohmann::json ms = nlohmann::json::array();
  for (size_t i = 0; i < motions.size(); ++i) {
    const M& m = motions[i];
    ms.push_back({{"seq", 100 + i},
                  {"L_mm", 40.0},
                  {"Tro_pred_s", 1.368},
                  {"Tro_s", 1.37},
                  {"Ttr_pred_ms", 5.2},
                  {"Ttr_ms", 5.4},
                  {"Tvr_s", 0.333},
                  {"t_s", 1.04},
                  {"arrival_error_ms", std::isnan(m.arrival_ms) ? nlohmann::json(nullptr)
                                                                : nlohmann::json(m.arrival_ms)},
                  {"model_a_s_per_mm", m.a},
                  {"model_b_s", m.b}});
  }
  const double a = motions.empty() ? a0 : motions.back().a;
  const double b = motions.empty() ? b0 : motions.back().b;
  return {{"ft_delay_ms", {{"p50", 5.1}}},
          {"sync",
           {{"mode", mode},
            {"discrepancy_mm_p95", disc_p95},
            {"arrival_error_ms_p95", 12.5},
            {"commands_refused", 7},
            {"task_time_s", task_s},
            {"discrepancy_mm",
             {{"mean", disc_mean},
              {"p50", disc_mean},
              {"p95", disc_p95},
              {"max", disc_p95 * 2},
              {"count", 900}}},
            {"arrival_error_ms",
             {{"mean_signed", -3.25},
              {"p50_abs", 4.0},
              {"p95_abs", 12.5},
              {"max_abs", 20.0},
              {"count", motions.size()},
              {"unmatched", 0}}},
            {"mis_operations", 2},
            {"mis_operation_checked", 40},
            {"mis_operation_fraction", 0.05},
            {"commands_changed", 40},
            {"commands_gated", 3},
            {"motions_completed", motions.size()},
            {"motions_stopped", 1},
            {"blocking_timeouts", 0},
            {"vr_too_slow", 0},
            {"Ttr_pred_ms", 5.2},
            {"frame_period_ms", 16.7},
            {"model",
             {{"a_s_per_mm", a},
              {"b_s", b},
              {"initial_a_s_per_mm", a0},
              {"initial_b_s", b0},
              {"online", true},
              {"updates", motions.size()}}},
            {"motions", ms}}}};
}

std::vector<std::vector<std::string>> csvRows(const std::string& csv) {
  std::vector<std::vector<std::string>> rows;
  size_t start = 0;
  while (start < csv.size()) {
    const size_t end = csv.find('\n', start);
    rows.push_back(parseCsvLine(csv.substr(start, end - start)));
    start = end + 1;
  }
  return rows;
}

// The field of `row` under `column` of `header`.
std::string field(const std::vector<std::string>& header, const std::vector<std::string>& row,
                  const std::string& column) {
  for (size_t i = 0; i < header.size() && i < row.size(); ++i) {
    if (header[i] == column) return row[i];
  }
  FAIL("no column " << column);
  return "";
}

const tele::MotionModel kArm{0.022765, 0.457812};

}  // namespace

TEST_CASE("parseModes keeps the order and refuses unknown, repeated or empty modes") {
  CHECK(parseModes("off,blocking,predictive") == syncModes());
  CHECK(parseModes("predictive,off") == std::vector<std::string>{"predictive", "off"});
  for (const std::string bad : {"", "off,", ",off", "off,,blocking", "off,fast", "off,off"}) {
    INFO(bad);
    CHECK_THROWS_AS(parseModes(bad), tele::ConfigError);
  }
  CHECK_THROWS_WITH(parseModes("off,fast"), doctest::Contains("unknown mode 'fast'"));
}

TEST_CASE(
    "planSessions: each mode and repeat with its seed, the user's sets last, then the "
    "online run with the model doubled") {
  PlanOptions o;
  o.modes = {"off", "predictive"};
  o.repeats = 2;
  o.user_sets = {"link.delay_ms=20", "operator.seed=9"};
  o.online_run = true;
  o.profile_model = {0.025, 0.5};
  const auto plan = planSessions(o);
  REQUIRE(plan.size() == 5);
  CHECK(plan[0].name() == "off_r0");
  CHECK(plan[1].name() == "off_r1");
  CHECK(plan[2].name() == "predictive_r0");
  CHECK(plan[3].name() == "predictive_r1");
  CHECK(plan[4].name() == "blocking-online_r0");
  CHECK(plan[1].sets == std::vector<std::string>{"sync.mode=off", "operator.repeat=false",
                                                 "operator.seed=2", "link.delay_ms=20",
                                                 "operator.seed=9"});
  CHECK(plan[2].sets.front() == "sync.mode=predictive");
  CHECK(plan[4].sets == std::vector<std::string>{"sync.mode=blocking", "operator.repeat=false",
                                                 "operator.seed=1", "link.delay_ms=20",
                                                 "operator.seed=9",
                                                 "sync.model_file=", "sync.model_a_s_per_mm=0.05",
                                                 "sync.model_b_s=1", "sync.online=true"});
  o.online_run = false;
  CHECK(planSessions(o).size() == 4);
}

TEST_CASE("checkSyncMetrics wants a sync object of the expected mode") {
  CHECK(checkSyncMetrics(master("blocking", 1, 2, 3), "blocking").empty());
  CHECK(checkSyncMetrics(master("off", 1, 2, 3), "blocking").find("'off'") != std::string::npos);
  CHECK(checkSyncMetrics({{"ft_delay_ms", {{"p50", 5}}}}, "off").find("no \"sync\"") !=
        std::string::npos);
  CHECK_FALSE(checkSyncMetrics(nlohmann::json::array(), "off").empty());
}

TEST_CASE("sync_modes.csv: one row per session with master.json's figures") {
  std::vector<SessionResult> s = {
      readSession("off", 0, master("off", 20.5, 41.25, 60.0)),
      readSession("blocking-online", 0,
                  master("blocking", 1.5, 3.0, 70.0, {{2.0, 0.03, 0.6}, {1.0, 0.0228, 0.4578}}))};
  // A session whose engine left a figure out still gets its row, with that cell empty.
  nlohmann::json partial = master("predictive", 2.0, 4.0, 61.0);
  partial["sync"].erase("task_time_s");
  partial["sync"]["discrepancy_mm"].erase("max");
  s.push_back(readSession("predictive", 1, partial));

  const auto rows = csvRows(sessionsCsv(s));
  REQUIRE(rows.size() == 4);
  const auto& h = rows[0];
  CHECK(h == std::vector<std::string>{
                 "mode", "repeat", "discrepancy_mm_mean", "discrepancy_mm_p95",
                 "discrepancy_mm_max", "arrival_error_ms_p95", "arrival_error_ms_mean_signed",
                 "task_time_s", "commands_refused", "mis_operations", "mis_operation_fraction",
                 "motions_completed", "blocking_timeouts", "model_a_s_per_mm", "model_b_s"});
  CHECK(rows[1] == std::vector<std::string>{"off", "0", "20.5", "41.25", "82.5", "12.5", "-3.25",
                                            "60", "7", "2", "0.05", "0", "0", "0.022765",
                                            "0.457812"});
  CHECK(field(h, rows[2], "mode") == "blocking-online");
  CHECK(field(h, rows[2], "motions_completed") == "2");
  CHECK(field(h, rows[2], "model_a_s_per_mm") == "0.0228");
  CHECK(field(h, rows[3], "repeat") == "1");
  CHECK(field(h, rows[3], "task_time_s").empty());
  CHECK(field(h, rows[3], "discrepancy_mm_max").empty());
  CHECK(field(h, rows[3], "discrepancy_mm_p95") == "4");
  CHECK(s[1].value("initial_a_s_per_mm") == doctest::Approx(0.022765));
  CHECK(std::isnan(s[0].value("no_such_figure")));
}

TEST_CASE("sync_motions.csv: one row per motion, 1-based index, an empty cell for null") {
  const std::vector<SessionResult> s = {
      readSession("blocking", 0,
                  master("blocking", 1, 2, 3, {{4.5, 0.03, 0.5}, {NAN, 0.025, 0.46}})),
      readSession("off", 1, master("off", 1, 2, 3, {{-900.0, 0.022765, 0.457812}}))};
  const auto rows = csvRows(motionsCsv(s));
  REQUIRE(rows.size() == 4);
  const auto& h = rows[0];
  CHECK(h == std::vector<std::string>{"mode", "repeat", "index", "seq", "L_mm", "Tro_pred_s",
                                      "Tro_s", "Ttr_pred_ms", "Ttr_ms", "Tvr_s", "t_s",
                                      "arrival_error_ms", "model_a_s_per_mm", "model_b_s"});
  CHECK(rows[1] == std::vector<std::string>{"blocking", "0", "1", "100", "40", "1.368", "1.37",
                                            "5.2", "5.4", "0.333", "1.04", "4.5", "0.03", "0.5"});
  CHECK(field(h, rows[2], "index") == "2");
  CHECK(field(h, rows[2], "seq") == "101");
  CHECK(field(h, rows[2], "arrival_error_ms").empty());
  CHECK(field(h, rows[3], "mode") == "off");
  CHECK(field(h, rows[3], "repeat") == "1");
  CHECK(field(h, rows[3], "index") == "1");
  CHECK(field(h, rows[3], "arrival_error_ms") == "-900");
  // No motions array at all: no rows, no failure.
  nlohmann::json none = master("off", 1, 2, 3);
  none["sync"].erase("motions");
  CHECK(readSession("off", 0, none).motions.empty());
}

TEST_CASE(
    "compareModes: off/predictive discrepancy p95 and predictive/off task time of the "
    "medians over repeats") {
  const std::vector<SessionResult> s = {
      readSession("off", 0, master("off", 5, 10, 60)),
      readSession("off", 1, master("off", 5, 30, 62)),
      readSession("off", 2, master("off", 5, 20, 64)),
      readSession("predictive", 0, master("predictive", 1, 2, 63)),
      readSession("predictive", 1, master("predictive", 1, 4, 65)),
      readSession("predictive", 2, master("predictive", 1, 3, 67)),
      // The online run is a blocking session; it must not count as either mode.
      readSession("blocking-online", 0, master("blocking", 1, 1000, 1))};
  CHECK(modeMedian(s, "off", "discrepancy_mm_p95") == 20);
  CHECK(modeMedian(s, "predictive", "task_time_s") == 65);
  const Comparison c = compareModes(s);
  CHECK(c.discrepancy_p95_off_over_predictive == doctest::Approx(20.0 / 3.0));
  CHECK(c.task_time_predictive_over_off == doctest::Approx(65.0 / 62.0));

  // Without predictive, or with a zero divisor, there is no ratio.
  const std::vector<SessionResult> off_only(s.begin(), s.begin() + 3);
  CHECK(std::isnan(compareModes(off_only).discrepancy_p95_off_over_predictive));
  const std::vector<SessionResult> zero = {
      readSession("off", 0, master("off", 1, 5, 0)),
      readSession("predictive", 0, master("predictive", 0, 0, 5))};
  CHECK(std::isnan(compareModes(zero).discrepancy_p95_off_over_predictive));
  CHECK(std::isnan(compareModes(zero).task_time_predictive_over_off));
}

TEST_CASE("convergenceIndex: the first motion from which a and b both stay within 5 %") {
  const double a = kArm.a_s_per_mm, b = kArm.b_s;
  auto motions = [](const std::vector<M>& ms) {
    return readSession("blocking-online", 0, master("blocking", 1, 1, 1, ms)).motions;
  };
  // In at 3, out at 4 (b 6 % off), in again from 5 on.
  const auto m = motions({{0, 2 * a, 2 * b},
                          {0, 1.3 * a, 1.2 * b},
                          {0, 1.04 * a, 0.97 * b},
                          {0, 1.01 * a, 1.06 * b},
                          {0, 0.96 * a, 1.049 * b},
                          {0, 1.0 * a, 1.0 * b}});
  CHECK(convergenceIndex(m, kArm) == std::optional<int>(5));
  CHECK(convergenceIndex(m, kArm, 0.10) == std::optional<int>(3));
  // a alone in the band is not enough; neither is a last motion out of it.
  CHECK_FALSE(convergenceIndex(motions({{0, a, 2 * b}, {0, a, 2 * b}}), kArm).has_value());
  CHECK_FALSE(convergenceIndex(motions({{0, a, b}, {0, 1.2 * a, b}}), kArm).has_value());
  CHECK_FALSE(convergenceIndex({}, kArm).has_value());
  // A motion without a model breaks the run.
  CHECK(convergenceIndex(motions({{0, a, b}, {0, NAN, b}, {0, a, b}}), kArm) ==
        std::optional<int>(3));
  CHECK(convergenceIndex(motions({{0, a, b}}), kArm) == std::optional<int>(1));
}

namespace {

// A whole experiment: off, blocking and predictive with two repeats, and the online run.
std::vector<SessionResult> experiment() {
  const double a = kArm.a_s_per_mm, b = kArm.b_s;
  std::vector<SessionResult> s;
  for (int r = 0; r < 2; ++r) {
    s.push_back(readSession(
        "off", r,
        master("off", 30 + r, 60 + 2 * r, 50 + r, {{-1200, a, b}, {-1100, a, b}, {-1300, a, b}})));
    s.push_back(readSession("blocking", r,
                            master("blocking", 3, 8, 90, {{5, a, b}, {NAN, a, b}, {-4, a, b}})));
    s.push_back(readSession(
        "predictive", r,
        master("predictive", 2 + r, 10 - 2 * r, 52, {{3, a, b}, {-2, a, b}, {1, a, b}})));
  }
  std::vector<M> online;
  for (int k = 1; k <= 12; ++k) {
    const double f = 1.0 + 1.0 / (k * k);  // 2, 1.25, 1.11, 1.0625, 1.04, ...
    online.push_back({1.0, f * a, f * b});
  }
  s.push_back(
      readSession("blocking-online", 0, master("blocking", 3, 9, 95, online, 2 * a, 2 * b)));
  return s;
}

ReportInfo info() {
  ReportInfo i;
  i.profile = "default (embedded:default)";
  i.duration_s = 80;
  i.repeats = 2;
  i.modes = syncModes();
  i.user_sets = {"link.delay_ms=20"};
  i.arm = kArm;
  i.online_start = {2 * kArm.a_s_per_mm, 2 * kArm.b_s};
  i.online_run = true;
  return i;
}

}  // namespace

TEST_CASE(
    "summary.md: a row per mode of medians, the ratios against issue 4's targets, and the "
    "online model's convergence") {
  const std::string md = summaryMarkdown(experiment(), info());
  INFO(md);
  // off: p95 medians of 60 and 62 -> 61; predictive: 10 and 8 -> 9; ratio 6.78.
  CHECK(md.find("| off | 2 | 30.50 | 61.00 | 122.00 | 12.5 | 50.50 | 7 | 2 |") !=
        std::string::npos);
  CHECK(md.find("| predictive | 2 | 2.50 | 9.00 | 18.00 |") != std::string::npos);
  CHECK(md.find("| blocking | 2 |") != std::string::npos);
  CHECK(md.find("| blocking-online | 1 |") != std::string::npos);
  CHECK(md.find("| discrepancy p95, off / predictive | 6.78x | at least 5x | met |") !=
        std::string::npos);
  CHECK(md.find("| task time, predictive / off | 1.030 | at most 1.10 | met |") !=
        std::string::npos);
  CHECK(md.find("| blocking: arrival error p95 | 12.5 ms | at most 30 ms | met |") !=
        std::string::npos);
  // 1 + 1/k^2 <= 1.05 from k = 5 on.
  CHECK(md.find("within 5 % from motion | 5 | by motion 20 | met |") != std::string::npos);
  CHECK(md.find("from motion 5 on") != std::string::npos);
  CHECK(md.find("`link.delay_ms=20`") != std::string::npos);

  // Without predictive and the online run, those figures are unknown rather than failed.
  std::vector<SessionResult> few;
  for (const auto& s : experiment()) {
    if (s.mode == "off" || s.mode == "blocking") few.push_back(s);
  }
  ReportInfo i = info();
  i.online_run = false;
  const std::string md2 = summaryMarkdown(few, i);
  INFO(md2);
  CHECK(md2.find("| discrepancy p95, off / predictive | n/a | at least 5x | n/a |") !=
        std::string::npos);
  CHECK(md2.find("| online model: a and b within 5 % from motion | n/a | by motion 20 | n/a |") !=
        std::string::npos);
  // An online model still off at the end never converged.
  std::vector<SessionResult> stuck = {readSession(
      "blocking-online", 0, master("blocking", 1, 1, 1, {{0, kArm.a_s_per_mm, 2 * kArm.b_s}}))};
  CHECK(summaryMarkdown(stuck, info()).find("from motion | never | by motion 20 | not met |") !=
        std::string::npos);
  const std::vector<SessionResult> off_only(few.begin(), few.begin() + 1);
  CHECK(summaryMarkdown(off_only, i)
            .find("| blocking: arrival error p95 | n/a | at most 30 ms | n/a |") !=
        std::string::npos);
  CHECK(md2.find("Not run (`--no-online-run`)") != std::string::npos);
  CHECK(md2.find("| predictive |") == std::string::npos);
}

TEST_CASE("the figures are well-formed SVG with a line per mode, the model ratios and the band") {
  const auto s = experiment();
  SUBCASE("arrival error: first repeat of each mode, the online run left out") {
    const tele::tools::Plot p = arrivalFigure(s);
    REQUIRE(p.series.size() == 3);
    CHECK(p.series[0].name == "off");
    CHECK(p.series[1].name == "blocking");
    CHECK(p.series[2].name == "predictive");
    CHECK(p.series[0].points[1] == std::pair<double, double>{2, -1100});
    const std::string svg = tele::tools::renderSvg(p);
    const auto x = checkXml(svg);
    INFO(x.error);
    REQUIRE(x.ok);
    CHECK(x.root == "svg");
    CHECK(x.count("polyline") == 3);
    CHECK(x.count("circle") == 8);  // blocking's unmatched motion is left out
  }
  SUBCASE("online model: a/a_true and b/b_true from the starting model, the band, a line at 1") {
    const tele::tools::Plot p = modelFigure(s, kArm);
    REQUIRE(p.series.size() == 4);
    CHECK(p.series[0].name == "a / a_true");
    REQUIRE(p.series[0].points.size() == 13);
    CHECK(p.series[0].points[0].first == 0);
    CHECK(p.series[0].points[0].second == doctest::Approx(2.0));
    CHECK(p.series[1].points[2].second == doctest::Approx(1.25));
    CHECK(p.series[2].points.front().second == doctest::Approx(0.95));
    CHECK(p.series[3].points.back() == std::pair<double, double>{12, 1.05});
    REQUIRE(p.reference_y.has_value());
    CHECK(*p.reference_y == 1.0);
    bool noted = false;
    for (const auto& n : p.notes) noted = noted || n.find("from motion 5 on") != std::string::npos;
    CHECK(noted);
    const auto x = checkXml(tele::tools::renderSvg(p));
    INFO(x.error);
    REQUIRE(x.ok);
    CHECK(x.count("polyline") == 4);
    CHECK(x.count("circle") == 13 + 13 + 2 + 2);
    // Without an online run the figure says so and still renders.
    const std::vector<SessionResult> no_online(s.begin(), s.end() - 1);
    const auto empty = modelFigure(no_online, kArm);
    CHECK(empty.series.empty());
    CHECK(checkXml(tele::tools::renderSvg(empty)).ok);
  }
  SUBCASE("discrepancy: p95 and mean at x = 1, 2, 3, the modes named in the notes") {
    const tele::tools::Plot p = discrepancyFigure(s, syncModes());
    REQUIRE(p.series.size() == 2);
    CHECK(p.series[0].points == std::vector<std::pair<double, double>>{{1, 61}, {2, 8}, {3, 9}});
    CHECK(p.series[1].points[2] == std::pair<double, double>{3, 2.5});
    REQUIRE_FALSE(p.notes.empty());
    CHECK(p.notes[0] == "x: 1 = off, 2 = blocking, 3 = predictive");
    CHECK(p.x_label == "mode: 1 = off, 2 = blocking, 3 = predictive");
    const auto x = checkXml(tele::tools::renderSvg(p));
    INFO(x.error);
    REQUIRE(x.ok);
    CHECK(x.count("polyline") == 2);
    CHECK(x.count("circle") == 6);
  }
}

TEST_CASE("resultsJson: each session, per-mode medians, the ratios and the convergence") {
  const nlohmann::json j = resultsJson(experiment(), info());
  REQUIRE(j["sessions"].size() == 7);
  CHECK(j["sessions"][6]["name"] == "blocking-online_r0");
  CHECK(j["sessions"][6]["motions"] == 12);
  CHECK(j["modes"]["off"]["discrepancy_mm_p95"].get<double>() == 61);
  CHECK(j["comparison"]["discrepancy_p95_off_over_predictive"].get<double>() ==
        doctest::Approx(61.0 / 9.0));
  CHECK(j["online"]["converged_from_motion"] == 5);
  CHECK(j["online"]["start"]["a_s_per_mm"].get<double>() == doctest::Approx(2 * kArm.a_s_per_mm));
  // An unknown figure is null, not NaN (which JSON cannot hold).
  std::vector<SessionResult> s = {readSession("off", 0, {{"sync", {{"mode", "off"}}}})};
  const nlohmann::json k = resultsJson(s, info());
  CHECK(k["sessions"][0]["values"]["task_time_s"].is_null());
  CHECK(k["comparison"]["task_time_predictive_over_off"].is_null());
  CHECK(k["online"].is_null());
}
