// tele-sweep's table: reading a run's master.json (missing keys as NaN), medians over repeats,
// the derived columns, CSV quoting and the column order of sweep.csv.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/tools/sweep_table.hpp"
#include "tele/tools/table.hpp"

using namespace tele::sweep;
using namespace tele::tools;

namespace {

RunMetrics metricsOf(double p50, double p99, double jpeg_bytes) {
  return readRunMetrics({{"ft_delay_ms", {{"p50", p50}, {"p99", p99}, {"max", p99 + 1}}},
                         {"jpeg_bytes_mean", jpeg_bytes},
                         {"frames_decoded", 20},
                         {"haptic_wake_latency_us", {{"p99", 70.0}}}});
}

}  // namespace

TEST_CASE("median: odd and even counts, non-finite values ignored, NaN when none") {
  CHECK(median({3, 1, 2}) == 2);
  CHECK(median({4, 1, 3, 2}) == 2.5);
  CHECK(median({5}) == 5);
  CHECK(median({NAN, 7, 1, INFINITY}) == 4);
  CHECK(std::isnan(median({})));
  CHECK(std::isnan(median({NAN, NAN})));
}

TEST_CASE("CSV fields are quoted only when they need it, quotes doubled") {
  CHECK(csvField("multi") == "multi");
  CHECK(csvField("") == "");
  CHECK(csvField("0,1") == "\"0,1\"");
  CHECK(csvField("say \"hi\"") == "\"say \"\"hi\"\"\"");
  CHECK(csvField("two\nlines") == "\"two\nlines\"");
  CHECK(csvField(" padded") == "\" padded\"");
  CHECK(csvLine({"a", "", "0,1", "x\"y"}) == "a,,\"0,1\",\"x\"\"y\"\n");
}

TEST_CASE("parseCsvLine undoes csvLine") {
  const std::vector<std::string> fields = {"single", "", "0,1", "q\"uo,te\"", " edge ", "5.25"};
  std::string line = csvLine(fields);
  line.pop_back();  // the newline
  CHECK(parseCsvLine(line) == fields);
  CHECK(parseCsvLine("") == std::vector<std::string>{""});
  CHECK(parseCsvLine("a,b\r") == std::vector<std::string>{"a", "b"});
}

TEST_CASE("numbers print short and NaN prints as an empty field") {
  CHECK(csvNumber(5) == "5");
  CHECK(csvNumber(2.5) == "2.5");
  CHECK(csvNumber(0.1 + 0.2) == "0.3");
  CHECK(csvNumber(-0.25) == "-0.25");
  CHECK(csvNumber(NAN).empty());
  CHECK(csvNumber(INFINITY).empty());
}

TEST_CASE("a master.json without the video keys reads as NaN, never throws") {
  const RunMetrics m = readRunMetrics(
      {{"ft_delay_ms", {{"p50", 5.3}, {"p99", "oops"}}}, {"frames_dropped", nullptr}});
  CHECK(m.values.at("ft_delay_ms_p50") == 5.3);
  CHECK(std::isnan(m.values.at("ft_delay_ms_p99")));  // not a number
  CHECK(std::isnan(m.values.at("ft_delay_ms_max")));  // missing
  CHECK(std::isnan(m.values.at("frames_dropped")));   // null
  CHECK(std::isnan(m.values.at("video_latency_ms_p50")));
  const RunMetrics odd = readRunMetrics(nlohmann::json::array({1, 2}));
  CHECK(std::isnan(odd.values.at("ft_delay_ms_p50")));
  const RunMetrics odd2 = readRunMetrics({{"ft_delay_ms", 4}});
  CHECK(std::isnan(odd2.values.at("ft_delay_ms_p50")));
  CHECK(std::isnan(odd2.values.at("frames_shown_pct")));  // no slave.json
}

TEST_CASE("the frames shown are the master's decoded over the slave's sent") {
  const RunMetrics m = readRunMetrics({{"frames_decoded", 90}}, {{"frames_sent", 120}});
  CHECK(m.values.at("frames_sent") == 120);
  CHECK(m.values.at("frames_shown_pct") == doctest::Approx(75.0));
  const RunMetrics none = readRunMetrics({{"frames_decoded", 0}}, {{"frames_sent", 0}});
  CHECK(std::isnan(none.values.at("frames_shown_pct")));  // video off: nothing sent
}

TEST_CASE("a row holds the point's settings, medians over repeats and the derived columns") {
  const auto axes = parseAxes({"threading.mode=single", "video.quality=50"}, "--grid");
  const Point pt = expandGrid(axes)[0];
  const tele::Profile p =
      tele::loadProfile("default", pt.overrides({"threading.cpus=0,1", "link.delay_ms=5.5"}));
  const Row r = makeRow(pt, p,
                        {metricsOf(5.6, 6.0, 276480), metricsOf(5.8, 6.4, 276480 * 2),
                         metricsOf(5.7, 9.0, 276480 * 3)});
  CHECK(r.text.at("threading") == "single");
  CHECK(r.text.at("cpus") == "0,1");
  CHECK(r.text.at("point") == "p000-single-50");
  CHECK(r.number("quality") == 50);
  CHECK(r.number("width") == 1280);
  CHECK(r.number("height") == 720);
  CHECK(r.number("fps") == p.video.fps);
  CHECK(r.number("repeats") == 3);
  CHECK(r.number("ft_delay_ms_p50") == doctest::Approx(5.7));
  CHECK(r.number("ft_delay_ms_p99") == doctest::Approx(6.4));
  CHECK(r.number("ft_delay_ms_max") == doctest::Approx(7.4));
  CHECK(r.number("frames_decoded") == 20);
  CHECK(r.number("haptic_wake_latency_us_p99") == 70);
  // The median JPEG is a fifth of the 1280 x 720 x 3 = 2764800 raw bytes.
  CHECK(r.number("jpeg_bytes_mean") == 552960);
  CHECK(r.number("compression_rate") == doctest::Approx(0.8));
  CHECK(r.number("link_delay_ms") == 5.5);
  CHECK(r.number("ft_excess_ms_p50") == doctest::Approx(0.2));
  CHECK(r.number("ft_excess_ms_p99") == doctest::Approx(0.9));
  CHECK(std::isnan(r.number("video_latency_ms_p50")));
  CHECK(std::isnan(r.number("no_such_column")));

  // Without the link the master talks to the slave directly: nothing to subtract.
  const tele::Profile direct = tele::loadProfile("default", {"link.enabled=false"});
  const Row d = makeRow(pt, direct, {metricsOf(0.4, 0.9, NAN)});
  CHECK(d.number("link_delay_ms") == 0);
  CHECK(d.number("ft_excess_ms_p50") == doctest::Approx(0.4));
  CHECK(std::isnan(d.number("compression_rate")));
}

TEST_CASE("sweep.csv: required columns first, then point, unshown axes and extras") {
  const auto axes = parseAxes(
      {"threading.mode=single,multi", "resolution=640x480", "link.jitter_ms=0,0.5"}, "--grid");
  const auto columns = csvColumns(axes);
  const auto& required = requiredColumns();
  REQUIRE(columns.size() > required.size() + 2);
  const std::vector<std::string> expect_start = {"threading",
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
  CHECK(required == expect_start);
  CHECK(std::vector<std::string>(columns.begin(), columns.begin() + 20) == expect_start);
  CHECK(columns[20] == "point");
  CHECK(columns[21] == "link.jitter_ms");  // resolution and threading.mode already have columns
  CHECK(std::count(columns.begin(), columns.end(), "repeats") == 1);

  // One line per row; the CPU list is quoted, unknown figures are empty.
  const auto points = expandGrid(axes);
  std::vector<Row> rows;
  for (const auto& pt : points) {
    const tele::Profile p = tele::loadProfile("default", pt.overrides({"threading.cpus=0,1"}));
    rows.push_back(makeRow(pt, p, {metricsOf(5.3, 5.5, NAN)}));
  }
  const std::string csv = renderCsv(rows, columns);
  std::vector<std::string> lines;
  for (size_t at = 0, nl; (nl = csv.find('\n', at)) != std::string::npos; at = nl + 1)
    lines.push_back(csv.substr(at, nl - at));
  REQUIRE(lines.size() == 1 + points.size());
  CHECK(parseCsvLine(lines[0]) == columns);
  const auto f = parseCsvLine(lines[4]);
  REQUIRE(f.size() == columns.size());
  CHECK(f[0] == "multi");
  CHECK(f[2] == "0,1");
  CHECK(lines[4].find("\"0,1\"") != std::string::npos);
  CHECK(f[3] == "640");
  CHECK(f[4] == "480");
  CHECK(f[7].empty());  // compression_rate without jpeg_bytes_mean
  CHECK(f[9] == "5.3");
  CHECK(f[21] == "0.5");
}
