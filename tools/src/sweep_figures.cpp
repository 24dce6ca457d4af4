#include "tele/tools/sweep_figures.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <sstream>

namespace tele::sweep {

using tools::Plot;
using tools::Series;

namespace {

// Shades of one hue per threading mode, dark to light and back, so neighbours differ.
const std::vector<std::string>& palette(const std::string& mode) {
  static const std::vector<std::string> kReds = {"#b2182b", "#ef6548", "#7f0000", "#fc8d59",
                                                 "#d7301f", "#fdbb84", "#990000", "#e34a33"};
  static const std::vector<std::string> kBlues = {"#2166ac", "#6baed6", "#08306b", "#4393c3",
                                                  "#08519c", "#9ecae1", "#084594", "#3182bd"};
  static const std::vector<std::string> kGreens = {"#1b7837", "#5aae61", "#00441b", "#a6dba0"};
  if (mode == "single") return kReds;
  if (mode == "multi") return kBlues;
  return kGreens;
}

std::string modeLabel(const std::string& mode) {
  if (mode == "single" || mode == "multi") return mode + "-thread";
  return mode.empty() ? "?" : mode;
}

std::string shortKey(const std::string& key) {
  const auto dot = key.rfind('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

std::string number(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

// One line of the figure: its threading mode, legend name and (x, p50, p99) points.
struct Line {
  std::string mode;
  std::string name;
  std::vector<std::array<double, 3>> points;
};

}  // namespace

FigureSpec fig8Spec() {
  return {"FT delay vs image compression rate (cf. the paper's Fig. 8)",
          "compression_rate",
          "image compression rate (1 - JPEG bytes / raw RGB bytes)",
          {"video.quality"}};
}

FigureSpec fig9Spec() {
  return {"FT delay vs frame rate (cf. the paper's Fig. 9)",
          "fps",
          "frame rate [frames/s]",
          {"video.fps"}};
}

Plot ftDelayFigure(const std::vector<Row>& rows, const std::vector<Axis>& axes,
                   const FigureSpec& spec) {
  Plot plot;
  plot.title = spec.title;
  plot.x_label = spec.x_label;
  plot.y_label = "FT delay [ms]";

  // Axes that split lines: those that vary, other than the mode and the x axes.
  std::vector<std::string> split;
  for (const auto& a : axes) {
    const bool moves_x =
        std::find(spec.x_axes.begin(), spec.x_axes.end(), a.key) != spec.x_axes.end();
    if (a.values.size() > 1 && a.key != "threading.mode" && !moves_x) split.push_back(a.key);
  }

  // Rows into lines, in order of first appearance.
  std::vector<Line> lines;
  std::map<std::string, size_t> index;
  for (const auto& r : rows) {
    const auto t = r.text.find("threading");
    const std::string mode = t == r.text.end() ? "" : t->second;
    std::string key = mode;
    std::string name = modeLabel(mode);
    for (const auto& k : split) {
      const std::string* v = r.point.value(k);
      const std::string shown = v ? *v : "?";
      key += "\x1f" + shown;
      name += ", " + shortKey(k) + "=" + shown;
    }
    auto [it, fresh] = index.emplace(key, lines.size());
    if (fresh) lines.push_back({mode, name, {}});
    lines[it->second].points.push_back(
        {r.number(spec.x_column), r.number("ft_delay_ms_p50"), r.number("ft_delay_ms_p99")});
  }

  // Each line as a solid p50 series and a dashed p99 companion, shaded within its mode's hue.
  std::map<std::string, size_t> shade;
  bool any_x = false;
  for (auto& l : lines) {
    // NaN x sorts last (a strict weak order, unlike operator< on NaN).
    std::stable_sort(l.points.begin(), l.points.end(), [](const auto& a, const auto& b) {
      return !std::isnan(a[0]) && (std::isnan(b[0]) || a[0] < b[0]);
    });
    const auto& colors = palette(l.mode);
    const std::string color = colors[shade[l.mode]++ % colors.size()];
    Series p50{l.name, color, false, {}};
    Series p99{"", color, true, {}};
    for (const auto& [x, y50, y99] : l.points) {
      any_x = any_x || std::isfinite(x);
      p50.points.emplace_back(x, y50);
      p99.points.emplace_back(x, y99);
    }
    plot.series.push_back(std::move(p50));
    plot.series.push_back(std::move(p99));
  }
  plot.notes.emplace_back("solid: p50, dashed: p99 (medians over repeats)");
  if (!rows.empty() && !any_x) {
    plot.notes.push_back("no " + spec.x_column + " in the runs' metrics");
  }

  // The emulated one-way delay is the floor the FT delay cannot go under.
  if (!rows.empty()) {
    const double link_ms = rows.front().number("link_delay_ms");
    const bool same = std::all_of(rows.begin(), rows.end(), [&](const Row& r) {
      return r.number("link_delay_ms") == link_ms;
    });
    if (same && std::isfinite(link_ms)) {
      plot.reference_y = link_ms;
      plot.reference_label = "emulated one-way delay (" + number(link_ms) + " ms)";
    }
  }
  return plot;
}

}  // namespace tele::sweep
