// The tables the tools write: CSV fields and lines (RFC 4180 quoting) and their inverse, and the
// median that a row of medians over repeated runs is made of. Used by tele-sweep's sweep.csv,
// tele-sync-experiment's CSVs and tele-window-bench's results.csv.
//
//   std::string csv = tele::tools::csvLine({"mode", "p95"});
//   csv += tele::tools::csvLine({"off", tele::tools::csvNumber(297.1)});
//   const double m = tele::tools::median({5.2, NAN, 5.4});  // 5.3: NaN is left out
//
// Not real-time.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace tele::tools {

// The median of the finite values of `v`; NaN when there is none.
double median(std::vector<double> v);

// One CSV field, quoted (RFC 4180) when it holds a comma, a quote, a line break or an edge space.
std::string csvField(std::string_view s);
// A number as a CSV field: empty for NaN or infinity, no trailing zeros.
std::string csvNumber(double v);
// The fields joined by commas, each through csvField, with a final newline.
std::string csvLine(const std::vector<std::string>& fields);
// The inverse of csvLine for one line (without its newline).
std::vector<std::string> parseCsvLine(std::string_view line);

}  // namespace tele::tools
