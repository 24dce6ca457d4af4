#include "tele/tools/svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tele::tools {

namespace {

// Layout in pixels: room for tick labels and axis titles around the plot area, legend on the right.
constexpr int kLeft = 80;
constexpr int kTop = 48;
constexpr int kBottom = 60;
constexpr int kLegendWidth = 290;
constexpr int kLegendRow = 18;

std::string px(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

std::string tickLabel(double v, double step) {
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  if (std::abs(v) < step * 1e-6) v = 0.0;  // no "-0.00"
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string text(double x, double y, const std::string& s, const std::string& attrs = "") {
  return "<text x=\"" + px(x) + "\" y=\"" + px(y) + "\"" + (attrs.empty() ? "" : " " + attrs) +
         ">" + xmlEscape(s) + "</text>\n";
}

std::string line(double x1, double y1, double x2, double y2, const std::string& attrs) {
  return "<line x1=\"" + px(x1) + "\" y1=\"" + px(y1) + "\" x2=\"" + px(x2) + "\" y2=\"" + px(y2) +
         "\" " + attrs + "/>\n";
}

std::string strokeOf(const std::string& color, bool dashed, double width) {
  return "stroke=\"" + xmlEscape(color) + "\" stroke-width=\"" + px(width) + "\"" +
         (dashed ? " stroke-dasharray=\"6 4\"" : "");
}

}  // namespace

std::string xmlEscape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (const char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

Scale niceScale(double lo, double hi, int target) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = 0;
    hi = 1;
  }
  if (hi < lo) std::swap(lo, hi);
  // A single value still needs a range around it.
  if (hi - lo <= 1e-12 * std::max(1.0, std::abs(hi))) {
    const double pad = lo == 0 ? 0.5 : std::abs(lo) * 0.05;
    lo -= pad;
    hi += pad;
  }
  // A little air so that markers do not sit on the frame.
  const double span = hi - lo;
  lo -= 0.04 * span;
  hi += 0.04 * span;
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double norm = raw / mag;
  const double step = (norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10) * mag;
  return {std::floor(lo / step + 1e-9) * step, std::ceil(hi / step - 1e-9) * step, step};
}

std::string renderSvg(const Plot& plot) {
  // Data range over every finite point and the reference line.
  double x_min = INFINITY, x_max = -INFINITY, y_min = INFINITY, y_max = -INFINITY;
  size_t n_points = 0;
  for (const auto& s : plot.series) {
    for (const auto& [x, y] : s.points) {
      if (!std::isfinite(x) || !std::isfinite(y)) continue;
      ++n_points;
      x_min = std::min(x_min, x);
      x_max = std::max(x_max, x);
      y_min = std::min(y_min, y);
      y_max = std::max(y_max, y);
    }
  }
  if (n_points == 0) {
    x_min = y_min = 0;
    x_max = y_max = 1;
  }
  const bool has_ref = plot.reference_y && std::isfinite(*plot.reference_y);
  if (has_ref && n_points > 0) {
    y_min = std::min(y_min, *plot.reference_y);
    y_max = std::max(y_max, *plot.reference_y);
  }
  const Scale sx = niceScale(x_min, x_max, 8);
  const Scale sy = niceScale(y_min, y_max, 6);

  // The legend sets the least height: one row per named series, reference and note.
  size_t legend_rows = plot.notes.size() + (has_ref ? 1 : 0);
  for (const auto& s : plot.series) legend_rows += s.name.empty() ? 0 : 1;
  const int w = plot.width_px;
  const int h =
      std::max(plot.height_px, kTop + 30 + static_cast<int>(legend_rows) * kLegendRow + kBottom);
  const double pw = w - kLeft - kLegendWidth - 20;
  const double ph = h - kTop - kBottom;
  auto mapX = [&](double x) { return kLeft + (x - sx.lo) / (sx.hi - sx.lo) * pw; };
  auto mapY = [&](double y) { return kTop + ph - (y - sy.lo) / (sy.hi - sy.lo) * ph; };

  std::string svg = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(w) + "\" height=\"" +
         std::to_string(h) + "\" viewBox=\"0 0 " + std::to_string(w) + " " + std::to_string(h) +
         "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg += "<rect x=\"0\" y=\"0\" width=\"" + std::to_string(w) + "\" height=\"" + std::to_string(h) +
         "\" fill=\"white\"/>\n";
  svg += text(kLeft + pw / 2, 26, plot.title,
              "text-anchor=\"middle\" font-size=\"15\" font-weight=\"bold\"");

  // Grid lines and ticks with their labels, then the frame and the axis titles.
  const int nx = static_cast<int>(std::lround((sx.hi - sx.lo) / sx.step));
  for (int i = 0; i <= nx; ++i) {
    const double v = sx.lo + i * sx.step;
    const double x = mapX(v);
    svg += line(x, kTop, x, kTop + ph, "stroke=\"#e4e4e4\" stroke-width=\"1\"");
    svg += line(x, kTop + ph, x, kTop + ph + 5, "stroke=\"#333\" stroke-width=\"1\"");
    svg += text(x, kTop + ph + 19, tickLabel(v, sx.step), "text-anchor=\"middle\"");
  }
  const int ny = static_cast<int>(std::lround((sy.hi - sy.lo) / sy.step));
  for (int i = 0; i <= ny; ++i) {
    const double v = sy.lo + i * sy.step;
    const double y = mapY(v);
    svg += line(kLeft, y, kLeft + pw, y, "stroke=\"#e4e4e4\" stroke-width=\"1\"");
    svg += line(kLeft - 5, y, kLeft, y, "stroke=\"#333\" stroke-width=\"1\"");
    svg += text(kLeft - 8, y + 4, tickLabel(v, sy.step), "text-anchor=\"end\"");
  }
  svg += "<rect x=\"" + px(kLeft) + "\" y=\"" + px(kTop) + "\" width=\"" + px(pw) + "\" height=\"" +
         px(ph) + "\" fill=\"none\" stroke=\"#333\" stroke-width=\"1\"/>\n";
  svg += text(kLeft + pw / 2, h - 16, plot.x_label, "text-anchor=\"middle\" font-size=\"13\"");
  const double yl = kTop + ph / 2;
  svg +=
      text(20, yl, plot.y_label,
           "text-anchor=\"middle\" font-size=\"13\" transform=\"rotate(-90 20 " + px(yl) + ")\"");
  if (n_points == 0) {
    svg += text(kLeft + pw / 2, kTop + ph / 2, "no data",
                "text-anchor=\"middle\" font-size=\"16\" fill=\"#888\"");
  }

  // The reference line under the data, then each series: its line, then its markers.
  if (has_ref && n_points > 0) {
    const double y = mapY(*plot.reference_y);
    svg += line(kLeft, y, kLeft + pw, y,
                "stroke=\"#666\" stroke-width=\"1.2\" "
                "stroke-dasharray=\"2 3\"");
  }
  for (const auto& s : plot.series) {
    std::string pts;
    std::string markers;
    for (const auto& [x, y] : s.points) {
      if (!std::isfinite(x) || !std::isfinite(y)) continue;
      pts += (pts.empty() ? "" : " ") + px(mapX(x)) + "," + px(mapY(y));
      markers += "<circle cx=\"" + px(mapX(x)) + "\" cy=\"" + px(mapY(y)) + "\" r=\"" +
                 (s.dashed ? "2.5" : "3.5") + "\" fill=\"" + xmlEscape(s.color) + "\"/>\n";
    }
    if (pts.empty()) continue;
    if (!s.markers_only) {
      svg += "<polyline fill=\"none\" " + strokeOf(s.color, s.dashed, s.dashed ? 1.4 : 2.0) +
             " points=\"" + pts + "\"/>\n";
    }
    if (!s.line_only) svg += markers;
  }

  // Legend: a sample of each named line, the reference, then the notes.
  const double lx = kLeft + pw + 20;
  double ly = kTop + 8;
  for (const auto& s : plot.series) {
    if (s.name.empty()) continue;
    // A scatter's sample is one dot: a zero-length line with round caps, the marker's size.
    if (s.markers_only) {
      svg +=
          line(lx + 14, ly, lx + 14, ly,
               "stroke=\"" + xmlEscape(s.color) + "\" stroke-width=\"7\" stroke-linecap=\"round\"");
    } else {
      svg += line(lx, ly, lx + 28, ly, strokeOf(s.color, s.dashed, 2.0));
    }
    svg += text(lx + 36, ly + 4, s.name);
    ly += kLegendRow;
  }
  if (has_ref) {
    svg += line(lx, ly, lx + 28, ly,
                "stroke=\"#666\" stroke-width=\"1.2\" "
                "stroke-dasharray=\"2 3\"");
    svg += text(lx + 36, ly + 4, plot.reference_label);
    ly += kLegendRow;
  }
  for (const auto& n : plot.notes) {
    svg += text(lx, ly + 4, n, "fill=\"#555\" font-size=\"11\"");
    ly += kLegendRow;
  }
  return svg + "</svg>\n";
}

}  // namespace tele::tools
