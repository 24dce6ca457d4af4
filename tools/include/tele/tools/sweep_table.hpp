// The results table of a latency sweep (tele-sweep): the figures of one run read from its
// master.json, one row per grid point with the median over the point's repeats, and the CSV
// text of the table (sweep.csv).
//
//   std::vector<tele::sweep::RunMetrics> runs = {tele::sweep::readRunMetrics(master_json)};
//   tele::sweep::Row row = tele::sweep::makeRow(point, profile, runs);
//   std::string csv = tele::sweep::renderCsv({row}, tele::sweep::csvColumns(axes));
//
// A key missing from master.json reads as NaN and prints as an empty CSV field: the tool keeps
// working while the engines add figures. Not real-time.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/tools/sweep_grid.hpp"

namespace tele::sweep {

// The columns every sweep.csv starts with, in this order.
const std::vector<std::string>& requiredColumns();

// The numeric figures of one run, by column name (ft_delay_ms_p50, frames_decoded, ...); NaN for
// a key that master.json lacks or that is not a number.
struct RunMetrics {
  std::map<std::string, double> values;
};
// The figures of master.json, and from slave.json the frames sent and the share of them shown
// (frames_shown_pct: decoded over sent). Never throws on a missing or mistyped key.
RunMetrics readRunMetrics(const nlohmann::json& master,
                          const nlohmann::json& slave = nlohmann::json::object());

// One row of sweep.csv: a grid point, its effective settings and its medians.
struct Row {
  Point point;
  std::map<std::string, std::string> text;  // threading, cpus, point, and extra axis columns
  std::map<std::string, double> numbers;    // every numeric column; NaN when unknown

  // The numeric column `name`, or NaN.
  [[nodiscard]] double number(const std::string& name) const;
};

// The row of `point`, whose effective profile is `p`, from the metrics of its repeats: medians
// of each figure, then compression_rate = 1 - jpeg_bytes_mean / (width * height * 3) and
// ft_excess = FT delay - the emulated one-way delay towards the master.
Row makeRow(const Point& point, const Profile& p, const std::vector<RunMetrics>& runs);

// The columns of sweep.csv for a grid: requiredColumns(), then point, a column for each axis key
// not already shown (e.g. link.jitter_ms), then the extra figures.
std::vector<std::string> csvColumns(const std::vector<Axis>& axes);

// The whole CSV: the header line, then one line per row.
std::string renderCsv(const std::vector<Row>& rows, const std::vector<std::string>& columns);

}  // namespace tele::sweep
