#include "tele/tools/sweep_table.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "tele/tools/table.hpp"

namespace tele::sweep {

using tools::csvLine;
using tools::csvNumber;
using tools::median;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Where each run figure lives in master.json.
struct MetricPath {
  const char* column;
  std::vector<const char*> path;
};
const std::vector<MetricPath>& metricPaths() {
  static const std::vector<MetricPath> kPaths = {
      {"jpeg_bytes_mean", {"jpeg_bytes_mean"}},
      {"ft_delay_ms_p50", {"ft_delay_ms", "p50"}},
      {"ft_delay_ms_p90", {"ft_delay_ms", "p90"}},
      {"ft_delay_ms_p99", {"ft_delay_ms", "p99"}},
      {"ft_delay_ms_p999", {"ft_delay_ms", "p999"}},
      {"ft_delay_ms_max", {"ft_delay_ms", "max"}},
      {"ft_delay_samples", {"ft_delay_ms", "count"}},
      {"ft_samples_lost", {"ft_samples_lost"}},
      {"video_latency_ms_p50", {"video_latency_ms", "p50"}},
      {"video_latency_ms_p99", {"video_latency_ms", "p99"}},
      {"video_latency_ms_max", {"video_latency_ms", "max"}},
      {"decode_ms_mean", {"decode_ms", "mean"}},
      {"decode_ms_p99", {"decode_ms", "p99"}},
      {"frames_decoded", {"frames_decoded"}},
      {"frames_dropped", {"frames_dropped"}},
      {"haptic_wake_latency_us_p99", {"haptic_wake_latency_us", "p99"}},
      {"master_cpu_percent", {"master_cpu_percent"}},
  };
  return kPaths;
}

// The number at `path` in `j`, NaN where a level is missing or the value is not a number.
double numberAt(const nlohmann::json& j, const std::vector<const char*>& path) {
  const nlohmann::json* node = &j;
  for (const char* key : path) {
    if (!node->is_object() || !node->contains(key)) return kNaN;
    node = &(*node)[key];
  }
  return node->is_number() ? node->get<double>() : kNaN;
}

// Axis keys that a required column already shows.
bool shownByRequiredColumns(const std::string& key) {
  static const std::vector<std::string> kShown = {
      "threading.mode", "threading.time_slice_us", "threading.cpus", "video.width",
      "video.height",   "video.quality",           "video.fps",      kResolutionAxis};
  return std::find(kShown.begin(), kShown.end(), key) != kShown.end();
}

const std::vector<std::string>& extraColumns() {
  static const std::vector<std::string> kExtra = {
      "repeats",         "link_delay_ms",    "ft_samples_lost",      "ft_delay_samples",
      "ft_delay_ms_p90", "ft_delay_ms_p999", "video_latency_ms_p99", "video_latency_ms_max",
      "decode_ms_p99",   "frames_sent",      "frames_shown_pct"};
  return kExtra;
}

std::string cpuList(const std::vector<int>& cpus) {
  std::string s;
  for (size_t i = 0; i < cpus.size(); ++i) s += (i ? "," : "") + std::to_string(cpus[i]);
  return s;
}

}  // namespace

const std::vector<std::string>& requiredColumns() {
  static const std::vector<std::string> kRequired = {"threading",
                                                     "time_slice_us",
                                                     "cpus",
                                                     "width",
                                                     "height",
                                                     "quality",
                                                     "fps",
                                                     "compression_rate",
                                                     "jpeg_bytes_mean",
                                                     "ft_delay_ms_p50",
                                                     "ft_delay_ms_p99",
                                                     "ft_delay_ms_max",
                                                     "ft_excess_ms_p50",
                                                     "ft_excess_ms_p99",
                                                     "video_latency_ms_p50",
                                                     "decode_ms_mean",
                                                     "frames_decoded",
                                                     "frames_dropped",
                                                     "haptic_wake_latency_us_p99",
                                                     "master_cpu_percent"};
  return kRequired;
}

RunMetrics readRunMetrics(const nlohmann::json& master, const nlohmann::json& slave) {
  RunMetrics m;
  for (const auto& [column, path] : metricPaths()) m.values[column] = numberAt(master, path);
  const double sent = numberAt(slave, {"frames_sent"});
  m.values["frames_sent"] = sent;
  m.values["frames_shown_pct"] = sent > 0 ? 100.0 * m.values["frames_decoded"] / sent : kNaN;
  return m;
}

double Row::number(const std::string& name) const {
  const auto it = numbers.find(name);
  return it == numbers.end() ? kNaN : it->second;
}

Row makeRow(const Point& point, const Profile& p, const std::vector<RunMetrics>& runs) {
  Row r;
  r.point = point;
  // The point's effective settings, as the engines saw them.
  r.text["point"] = point.name();
  r.text["threading"] = enumName(p.threading.mode);
  r.text["cpus"] = cpuList(p.threading.cpus);
  for (const auto& [key, v] : point.coords) {
    if (!shownByRequiredColumns(key)) r.text[key] = v;
  }
  r.numbers["time_slice_us"] = p.threading.time_slice_us;
  r.numbers["width"] = p.video.width;
  r.numbers["height"] = p.video.height;
  r.numbers["quality"] = p.video.quality;
  r.numbers["fps"] = p.video.fps;
  r.numbers["repeats"] = static_cast<double>(runs.size());
  const double link_ms = p.link.enabled ? p.link.to_master.delay_ms : 0.0;
  r.numbers["link_delay_ms"] = link_ms;

  // Medians over the repeats, figure by figure.
  std::set<std::string> columns;
  for (const auto& run : runs) {
    for (const auto& [column, value] : run.values) columns.insert(column);
  }
  for (const auto& column : columns) {
    std::vector<double> v;
    for (const auto& run : runs) {
      const auto it = run.values.find(column);
      v.push_back(it == run.values.end() ? kNaN : it->second);
    }
    r.numbers[column] = median(std::move(v));
  }

  // Derived from the medians (both are monotonic in them, so this is their median too).
  const double raw_bytes = 3.0 * p.video.width * p.video.height;
  r.numbers["compression_rate"] = 1.0 - r.number("jpeg_bytes_mean") / raw_bytes;
  r.numbers["ft_excess_ms_p50"] = r.number("ft_delay_ms_p50") - link_ms;
  r.numbers["ft_excess_ms_p99"] = r.number("ft_delay_ms_p99") - link_ms;
  return r;
}

std::vector<std::string> csvColumns(const std::vector<Axis>& axes) {
  std::vector<std::string> c = requiredColumns();
  c.emplace_back("point");
  for (const auto& a : axes) {
    if (!shownByRequiredColumns(a.key)) c.push_back(a.key);
  }
  c.insert(c.end(), extraColumns().begin(), extraColumns().end());
  return c;
}

std::string renderCsv(const std::vector<Row>& rows, const std::vector<std::string>& columns) {
  std::string out = csvLine(columns);
  for (const auto& r : rows) {
    std::vector<std::string> fields;
    fields.reserve(columns.size());
    for (const auto& c : columns) {
      const auto t = r.text.find(c);
      fields.push_back(t != r.text.end() ? t->second : csvNumber(r.number(c)));
    }
    out += csvLine(fields);
  }
  return out;
}

}  // namespace tele::sweep
