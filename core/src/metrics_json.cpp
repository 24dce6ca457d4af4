#include "tele/core/metrics_json.hpp"

#include <cstdio>
#include <fstream>

#include "tele/core/error.hpp"

namespace tele {

nlohmann::json histogramJson(const HistogramSnapshot& s, double divisor) {
  auto v = [&](double x) { return x / divisor; };
  return nlohmann::json{{"p50", v(s.percentile(50))},
                        {"p90", v(s.percentile(90))},
                        {"p99", v(s.percentile(99))},
                        {"p999", v(s.percentile(99.9))},
                        {"max", v(static_cast<double>(s.max))},
                        {"mean", v(s.mean())},
                        {"count", s.count}};
}

void writeJsonFile(const std::string& path, const nlohmann::json& j) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) throw Error("cannot write metrics file " + path);
    out << j.dump(2) << '\n';
    if (!out) throw Error("cannot write metrics file " + path);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw Error("cannot write metrics file " + path);
}

nlohmann::json readJsonFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot read " + path);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": " + e.what());
  }
}

}  // namespace tele
