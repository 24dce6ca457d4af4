// tele-sweep's figures, in the style of the paper's Figures 8 and 9: the force-torque delay
// (p50 solid, p99 dashed) against a swept quantity, one line per threading mode, and, when other
// axes vary too, one line per combination of their values. Lines are coloured by threading mode:
// reds for single, blues for multi, other hues for any other mode.
//
//   tele::tools::Plot fig8 = tele::sweep::ftDelayFigure(rows, axes, tele::sweep::fig8Spec());
//   std::string svg = tele::tools::renderSvg(fig8);
//
// Not real-time.
#pragma once

#include <string>
#include <vector>

#include "tele/tools/svg_plot.hpp"
#include "tele/tools/sweep_grid.hpp"
#include "tele/tools/sweep_table.hpp"

namespace tele::sweep {

struct FigureSpec {
  std::string title;
  std::string x_column;  // a numeric column of the table
  std::string x_label;
  std::vector<std::string> x_axes;  // axes that move a point along a line instead of making one
};

// Figure 8: FT delay against compression_rate (points along a line differ in video.quality).
FigureSpec fig8Spec();
// Figure 9: FT delay against fps (points along a line differ in video.fps).
FigureSpec fig9Spec();

// The figure of `rows` (from a grid of `axes`). Each line's points are sorted by x; a line's
// name lists its threading mode and the values of the other varying axes. When every row has
// the same emulated link delay, it is drawn as a reference line.
tools::Plot ftDelayFigure(const std::vector<Row>& rows, const std::vector<Axis>& axes,
                          const FigureSpec& spec);

}  // namespace tele::sweep
