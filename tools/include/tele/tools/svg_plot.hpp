// A small line-plot writer producing self-contained SVG (no external fonts, styles or scripts),
// for tele-sweep's and tele-calibrate's figures: a title, x and y axes with "nice" ticks, grid
// lines and labels, one polyline with a circle per point for each series (or only the circles, or
// only the line), an optional horizontal reference line and a legend.
//
//   tele::tools::Plot plot{"FT delay vs frame rate", "frame rate [frames/s]", "FT delay [ms]"};
//   plot.series.push_back({"multi-thread", "#2166ac", false, {{2, 5.3}, {5, 5.4}}});
//   std::string svg = tele::tools::renderSvg(plot);
//
// Non-finite points are left out. Not real-time.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace tele::tools {

struct Series {
  std::string name;   // legend entry; empty: not in the legend
  std::string color;  // any SVG colour, e.g. "#b2182b"
  bool dashed = false;
  std::vector<std::pair<double, double>> points;  // (x, y), joined in this order
  bool markers_only = false;  // a scatter: circles, no line (a dot in the legend)
  bool line_only = false;     // a line without circles, e.g. a fitted or reference curve
};

struct Plot {
  std::string title;
  std::string x_label;
  std::string y_label;
  std::vector<Series> series;
  std::optional<double> reference_y;  // a dotted horizontal line, e.g. the link delay
  std::string reference_label;
  std::vector<std::string> notes;  // extra lines under the legend
  int width_px = 900;
  int height_px = 520;  // grows when the legend needs more room
};

// The plot as an SVG document: one <polyline> per series with at least one finite point and one
// <circle> per finite point, but no polyline for a markers_only series and no circles for a
// line_only one; the legend and the reference line use <line> only (a scatter's legend dot is a
// zero-length line with round caps).
std::string renderSvg(const Plot& plot);

// An axis range covering [lo, hi] in steps of 1, 2 or 5 times a power of ten, about `target`
// steps; a degenerate or non-finite range is widened around its value.
struct Scale {
  double lo = 0;
  double hi = 1;
  double step = 0.2;
};
Scale niceScale(double lo, double hi, int target);

// `s` with &, <, >, " and ' replaced by XML entities.
std::string xmlEscape(std::string_view s);

}  // namespace tele::tools
