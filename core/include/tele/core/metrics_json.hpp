// JSON rendering of metrics (not real-time: called by the reporting side).
#pragma once

#include <nlohmann/json.hpp>

#include "tele/core/histogram.hpp"

namespace tele {

// {p50, p90, p99, p999, max, mean, count} of a histogram, each value divided by `divisor`
// (1e6 turns ns into ms, 1e3 into µs).
nlohmann::json histogramJson(const HistogramSnapshot& s, double divisor);

// Writes `j` to `path` atomically (temporary file, then rename). Throws tele::Error on failure.
void writeJsonFile(const std::string& path, const nlohmann::json& j);

// Reads a JSON file. Throws tele::Error naming the file on failure.
nlohmann::json readJsonFile(const std::string& path);

}  // namespace tele
