// tele-sweep's SVG writer and figures: well-formed XML with one polyline per drawn series and
// one circle per finite point, nice axis scales, and the lines of Figures 8 and 9 (one per
// threading mode and value of the other varying axes, coloured by mode).
#include <doctest/doctest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/tools/svg_plot.hpp"
#include "tele/tools/sweep_figures.hpp"
#include "xml_check.hpp"

using namespace tele::sweep;
using namespace tele::tools;
using tele::test::checkXml;

TEST_CASE("the XML check itself refuses what is not well-formed") {
  CHECK(checkXml("<svg><g/></svg>").ok);
  CHECK(checkXml("<?xml version=\"1.0\"?>\n<svg a='1' b=\"&amp;&#38;\">t &lt; u</svg>\n").ok);
  CHECK_FALSE(checkXml("<svg><g></svg>").ok);
  CHECK_FALSE(checkXml("<svg a=1/>").ok);
  CHECK_FALSE(checkXml("<svg a='1' a='2'/>").ok);
  CHECK_FALSE(checkXml("<svg>a & b</svg>").ok);
  CHECK_FALSE(checkXml("<svg/><svg/>").ok);
  CHECK_FALSE(checkXml("<svg>").ok);
  CHECK_FALSE(checkXml("").ok);
}

TEST_CASE("xmlEscape replaces the five special characters") {
  CHECK(xmlEscape("a<b & \"c\" 'd'>") == "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;");
  CHECK(xmlEscape("plain") == "plain");
}

TEST_CASE("niceScale covers the range in 1-2-5 steps, and widens a single value") {
  for (const auto& [lo, hi] : std::vector<std::pair<double, double>>{
           {0, 10}, {5.21, 5.36}, {0.85, 0.97}, {1, 60}, {-3, 2}, {1e-4, 3e-4}}) {
    const Scale s = niceScale(lo, hi, 6);
    INFO(lo << ".." << hi << " -> " << s.lo << ".." << s.hi << " step " << s.step);
    CHECK(s.lo <= lo);
    CHECK(s.hi >= hi);
    const double mantissa = s.step / std::pow(10.0, std::floor(std::log10(s.step)));
    CHECK((std::abs(mantissa - 1) < 1e-9 || std::abs(mantissa - 2) < 1e-9 ||
           std::abs(mantissa - 5) < 1e-9));
    const double steps = (s.hi - s.lo) / s.step;
    CHECK(steps >= 3);
    CHECK(steps <= 15);
  }
  const Scale one = niceScale(2, 2, 6);
  CHECK(one.lo < 2);
  CHECK(one.hi > 2);
  const Scale zero = niceScale(0, 0, 6);
  CHECK(zero.lo < 0);
  CHECK(zero.hi > 0);
  const Scale bad = niceScale(NAN, 1, 6);
  CHECK(std::isfinite(bad.lo));
  CHECK(std::isfinite(bad.hi));
}

TEST_CASE("renderSvg: one polyline per drawn series, one circle per finite point") {
  Plot plot;
  plot.title = "delay <ms> & rate";
  plot.x_label = "x";
  plot.y_label = "y";
  plot.series.push_back({"single-thread", "#b2182b", false, {{1, 5.3}, {2, 5.4}, {5, 5.6}}});
  plot.series.push_back({"", "#b2182b", true, {{1, 5.5}, {2, NAN}, {5, 5.9}}});
  plot.series.push_back({"never drawn", "#2166ac", false, {{NAN, 1}}});
  plot.reference_y = 5.0;
  plot.reference_label = "link";
  plot.notes = {"solid: p50, dashed: p99"};
  const std::string svg = renderSvg(plot);
  auto x = checkXml(svg);
  INFO(x.error);
  REQUIRE(x.ok);
  CHECK(x.root == "svg");
  CHECK(x.count("svg") == 1);
  CHECK(x.count("polyline") == 2);
  CHECK(x.count("circle") == 5);
  CHECK(svg.find("delay &lt;ms&gt; &amp; rate") != std::string::npos);
  CHECK(svg.find("stroke-dasharray=\"6 4\"") != std::string::npos);
  CHECK(svg.find("single-thread") != std::string::npos);
  CHECK(svg.find("no data") == std::string::npos);
  // Self-contained: nothing fetched from elsewhere.
  CHECK(svg.find("href") == std::string::npos);
  CHECK(svg.find("<script") == std::string::npos);
  CHECK(svg.find("@import") == std::string::npos);
}

TEST_CASE("renderSvg: a markers_only series is a scatter, a line_only one has no circles") {
  Plot plot;
  plot.title = "motion time";
  plot.series.push_back(
      {"samples", "#2166ac", false, {{2, 0.5}, {30, 1.1}, {NAN, 1}, {60, 1.8}}, true, false});
  plot.series.push_back({"fit", "#b2182b", false, {{2, 0.5}, {60, 1.8}}, false, true});
  plot.series.push_back({"paper", "#444", true, {{2, 0.5}, {60, 1.8}}, false, true});
  const std::string svg = renderSvg(plot);
  const auto x = checkXml(svg);
  INFO(x.error);
  REQUIRE(x.ok);
  // Circles for the scatter's finite points only; lines for the other two only.
  CHECK(x.count("circle") == 3);
  CHECK(x.count("polyline") == 2);
  // The scatter's legend entry is one round dot (a zero-length line), the lines' are strokes.
  CHECK(svg.find("stroke-linecap=\"round\"") != std::string::npos);
  CHECK(svg.find(">samples</text>") != std::string::npos);
  CHECK(svg.find(">paper</text>") != std::string::npos);

  // Without the flags the same series draw exactly as before: a polyline and circles each.
  Plot plain = plot;
  for (auto& s : plain.series) s.markers_only = s.line_only = false;
  const auto y = checkXml(renderSvg(plain));
  REQUIRE(y.ok);
  CHECK(y.count("circle") == 7);
  CHECK(y.count("polyline") == 3);
  CHECK(renderSvg(plain).find("stroke-linecap") == std::string::npos);
}

TEST_CASE("renderSvg without a finite point still draws axes and says so") {
  Plot plot;
  plot.title = "empty";
  plot.series.push_back({"a", "#000", false, {{NAN, NAN}}});
  const std::string svg = renderSvg(plot);
  auto x = checkXml(svg);
  INFO(x.error);
  REQUIRE(x.ok);
  CHECK(x.count("polyline") == 0);
  CHECK(x.count("circle") == 0);
  CHECK(x.count("line") > 10);  // ticks and grid
  CHECK(svg.find("no data") != std::string::npos);
}

namespace {

// Rows of a grid with made-up metrics: FT delay grows with fps and quality, more in single.
std::vector<Row> fakeRows(const std::vector<Axis>& axes) {
  std::vector<Row> rows;
  for (const auto& pt : expandGrid(axes)) {
    const tele::Profile p = tele::loadProfile("default", pt.overrides({}));
    const double k = p.threading.mode == tele::ThreadingMode::kSingle ? 0.1 : 0.01;
    const double p50 = 5.2 + k * p.video.fps * p.video.quality / 50;
    const double bytes = 3.0 * p.video.width * p.video.height * 0.3 * p.video.quality / 100.0;
    rows.push_back(makeRow(pt, p,
                           {readRunMetrics({{"ft_delay_ms", {{"p50", p50}, {"p99", p50 + 0.3}}},
                                            {"jpeg_bytes_mean", bytes}})}));
  }
  return rows;
}

}  // namespace

TEST_CASE("Figure 9: one line per threading mode and quality, points sorted by fps") {
  const auto axes =
      parseAxes({"threading.mode=single,multi", "video.quality=90,50", "video.fps=5,2"}, "--grid");
  const auto rows = fakeRows(axes);
  const Plot fig = ftDelayFigure(rows, axes, fig9Spec());
  // 2 modes x 2 qualities, each a p50 line and a dashed p99 companion.
  REQUIRE(fig.series.size() == 8);
  std::set<std::string> names;
  for (size_t i = 0; i < fig.series.size(); i += 2) {
    const Series& p50 = fig.series[i];
    const Series& p99 = fig.series[i + 1];
    CHECK_FALSE(p50.dashed);
    CHECK(p99.dashed);
    CHECK(p99.name.empty());
    CHECK(p99.color == p50.color);
    REQUIRE(p50.points.size() == 2);
    CHECK(p50.points[0].first == 2);  // sorted by x although the grid says 5,2
    CHECK(p50.points[1].first == 5);
    names.insert(p50.name);
  }
  CHECK(names == std::set<std::string>{"single-thread, quality=90", "single-thread, quality=50",
                                       "multi-thread, quality=90", "multi-thread, quality=50"});
  // Reds for single, blues for multi, each line its own shade.
  CHECK(fig.series[0].name.rfind("single", 0) == 0);
  CHECK(fig.series[0].color == "#b2182b");
  CHECK(fig.series[2].color == "#ef6548");
  CHECK(fig.series[4].name.rfind("multi", 0) == 0);
  CHECK(fig.series[4].color == "#2166ac");
  CHECK(fig.series[6].color == "#6baed6");
  REQUIRE(fig.reference_y.has_value());
  CHECK(*fig.reference_y == 5.0);

  const auto x = checkXml(renderSvg(fig));
  INFO(x.error);
  REQUIRE(x.ok);
  CHECK(x.count("polyline") == 8);
  CHECK(x.count("circle") == 16);
}

TEST_CASE("Figure 8: compression rate on x, one line per mode and fps") {
  const auto axes = parseAxes(
      {"threading.mode=single,multi", "video.fps=2,5", "video.quality=30,60,90"}, "--grid");
  const Plot fig = ftDelayFigure(fakeRows(axes), axes, fig8Spec());
  REQUIRE(fig.series.size() == 8);
  CHECK(fig.series[0].name == "single-thread, fps=2");
  REQUIRE(fig.series[0].points.size() == 3);
  // Lower quality compresses more: x ascending means quality descending.
  CHECK(fig.series[0].points[0].first < fig.series[0].points[2].first);
  CHECK(fig.series[0].points[0].second > fig.series[0].points[2].second);
  const auto x = checkXml(renderSvg(fig));
  REQUIRE(x.ok);
  CHECK(x.count("polyline") == 8);
  CHECK(x.count("circle") == 24);
}

TEST_CASE("a single point per line is still plotted; unknown x leaves a note") {
  const auto axes = parseAxes({"threading.mode=single,multi"}, "--grid");
  auto rows = fakeRows(axes);
  const Plot fig9 = ftDelayFigure(rows, axes, fig9Spec());
  REQUIRE(fig9.series.size() == 4);
  CHECK(fig9.series[0].name == "single-thread");
  CHECK(fig9.series[2].name == "multi-thread");
  auto x = checkXml(renderSvg(fig9));
  REQUIRE(x.ok);
  CHECK(x.count("polyline") == 4);
  CHECK(x.count("circle") == 4);

  // Before the video path lands master.json has no jpeg_bytes_mean: no compression rate.
  for (auto& r : rows) r.numbers["compression_rate"] = NAN;
  const Plot fig8 = ftDelayFigure(rows, axes, fig8Spec());
  CHECK(fig8.notes.back() == "no compression_rate in the runs' metrics");
  x = checkXml(renderSvg(fig8));
  REQUIRE(x.ok);
  CHECK(x.count("polyline") == 0);
}
