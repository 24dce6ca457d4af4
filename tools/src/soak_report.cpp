#include "tele/tools/soak_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace tele::soak {

namespace {

std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// A number as a CSV cell: empty for NaN, otherwise as short as it is exact to 6 digits.
std::string cell(double v) {
  if (!std::isfinite(v)) return "";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

bool atMost(double v, double limit) {
  return std::isfinite(v) && v <= limit;
}

std::string verdict(bool met) {
  return met ? "met" : "NOT met";
}

}  // namespace

MemoryGrowth memoryGrowth(const RssSeries& s, double warmup_s) {
  MemoryGrowth g;
  g.process = s.process;
  std::vector<RssSample> after;
  for (const auto& x : s.samples) {
    if (x.t_s >= warmup_s) after.push_back(x);
  }
  g.samples = after.size();
  if (after.size() < 2) return g;
  g.warm_kB = after.front().kB;
  g.end_kB = after.back().kB;
  g.max_kB = std::max_element(after.begin(), after.end(), [](const auto& a, const auto& b) {
               return a.kB < b.kB;
             })->kB;
  g.growth_kB = g.max_kB - g.warm_kB;
  // Least-squares slope of kB over time.
  double mt = 0.0;
  double mk = 0.0;
  for (const auto& x : after) {
    mt += x.t_s;
    mk += x.kB;
  }
  mt /= static_cast<double>(after.size());
  mk /= static_cast<double>(after.size());
  double stt = 0.0;
  double stk = 0.0;
  for (const auto& x : after) {
    stt += (x.t_s - mt) * (x.t_s - mt);
    stk += (x.t_s - mt) * (x.kB - mk);
  }
  g.slope_kB_per_min = stt > 0.0 ? stk / stt * 60.0 : kNaN;
  return g;
}

std::string resultsCsv(const SoakFigures& f) {
  std::vector<std::pair<std::string, double>> cols = {
      {"duration_s", f.duration_s},
      {"link_ms", f.link_ms},
      {"ft_delay_ms_p50", f.ft_delay_ms_p50},
      {"ft_delay_ms_p99", f.ft_delay_ms_p99},
      {"ft_delay_ms_p999", f.ft_delay_ms_p999},
      {"ft_delay_ms_max", f.ft_delay_ms_max},
      {"ft_excess_ms_p50", f.ftExcessP50()},
      {"ft_excess_ms_p99", f.ftExcessP99()},
      {"ft_samples", f.ft_samples},
      {"ft_samples_lost", f.ft_samples_lost},
      {"haptic_wake_us_p99", f.haptic_wake_us_p99},
      {"bare_wake_us_p99", f.bare_wake_us_p99},
      {"wake_ratio", f.wakeRatio()},
      {"control_wake_us_p99", f.control_wake_us_p99},
      {"frames_decoded", f.frames_decoded},
      {"frames_dropped", f.frames_dropped},
      {"video_latency_ms_p50", f.video_latency_ms_p50},
      {"master_cpu_percent", f.master_cpu_percent},
      {"slave_cpu_percent", f.slave_cpu_percent}};
  for (const auto& m : f.memory) {
    cols.emplace_back(m.process + "_warm_kB", m.warm_kB);
    cols.emplace_back(m.process + "_end_kB", m.end_kB);
    cols.emplace_back(m.process + "_growth_kB", m.growth_kB);
    cols.emplace_back(m.process + "_slope_kB_per_min", m.slope_kB_per_min);
  }
  std::string header;
  std::string row;
  for (const auto& [name, v] : cols) {
    header += (header.empty() ? "" : ",") + name;
    row += (row.empty() ? "" : ",") + cell(v);
  }
  return header + "\n" + row + "\n";
}

bool allTargetsMet(const SoakFigures& f) {
  bool met = !f.memory.empty();
  for (const auto& m : f.memory) met = met && atMost(m.growth_kB, kGrowthMaxKb);
  return met && atMost(f.ftExcessP50(), kFtExcessP50MaxMs) &&
         atMost(f.ftExcessP99(), kFtExcessP99MaxMs) && atMost(f.ft_samples_lost, 0.0) &&
         atMost(f.wakeRatio(), kWakeRatioMax);
}

std::string summaryMd(const SoakFigures& f, const SoakInfo& info) {
  std::ostringstream md;
  md << "# tele-soak\n\n"
     << "One long tele-demo session (slave, link emulator and master processes on loopback), "
        "each process's resident memory sampled every second, tele-bare-loop beside it.\n\n"
     << "- status: " << info.status << "\n"
     << "- settings: " << info.settings << "\n"
     << "- machine: " << info.machine << "; load average at the start " << info.load << "\n"
     << "- started " << info.started << (info.finished.empty() ? "" : ", finished " + info.finished)
     << "\n"
     << "- command: `" << info.command << "`\n\n"
     << "## Memory (VmRSS) after the warm-up of " << fixed(info.warmup_s, 0) << " s\n\n"
     << "Growth is the largest sample after the warm-up minus the first; the slope is the "
        "least-squares fit of the samples after the warm-up.\n\n"
     << "| process | after warm-up (kB) | end (kB) | max (kB) | growth (kB) | slope (kB/min) | "
        "samples | target |\n"
     << "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |\n";
  for (const auto& m : f.memory) {
    md << "| " << m.process << " | " << fixed(m.warm_kB, 0) << " | " << fixed(m.end_kB, 0) << " | "
       << fixed(m.max_kB, 0) << " | " << fixed(m.growth_kB, 0) << " | "
       << fixed(m.slope_kB_per_min, 1) << " | " << m.samples << " | < " << fixed(kGrowthMaxKb, 0)
       << " kB: " << verdict(atMost(m.growth_kB, kGrowthMaxKb)) << " |\n";
  }
  md << "\n## Force path and wake latency (whole run)\n\n"
     << "| figure | value | target |\n"
     << "| --- | ---: | --- |\n"
     << "| FT delay p50 (ms) | " << fixed(f.ft_delay_ms_p50, 3) << " | |\n"
     << "| FT delay p99 (ms) | " << fixed(f.ft_delay_ms_p99, 3) << " | |\n"
     << "| FT delay p99.9 (ms) | " << fixed(f.ft_delay_ms_p999, 3) << " | |\n"
     << "| FT delay max (ms) | " << fixed(f.ft_delay_ms_max, 3) << " | |\n"
     << "| FT delay over the link (" << fixed(f.link_ms, 2) << " ms), p50 (ms) | "
     << fixed(f.ftExcessP50(), 3) << " | <= " << fixed(kFtExcessP50MaxMs, 1)
     << " ms: " << verdict(atMost(f.ftExcessP50(), kFtExcessP50MaxMs)) << " |\n"
     << "| FT delay over the link, p99 (ms) | " << fixed(f.ftExcessP99(), 3)
     << " | <= " << fixed(kFtExcessP99MaxMs, 1)
     << " ms: " << verdict(atMost(f.ftExcessP99(), kFtExcessP99MaxMs)) << " |\n"
     << "| FT samples taken by the haptic loop | " << fixed(f.ft_samples, 0) << " | |\n"
     << "| FT samples lost | " << fixed(f.ft_samples_lost, 0)
     << " | 0: " << verdict(atMost(f.ft_samples_lost, 0.0)) << " |\n"
     << "| haptic wake latency p99 (us) | " << fixed(f.haptic_wake_us_p99, 1) << " | |\n"
     << "| bare loop wake latency p99 (us) | " << fixed(f.bare_wake_us_p99, 1) << " | |\n"
     << "| wake p99 ratio, haptic / bare | " << fixed(f.wakeRatio(), 2)
     << " | <= " << fixed(kWakeRatioMax, 1) << ": " << verdict(atMost(f.wakeRatio(), kWakeRatioMax))
     << " |\n"
     << "| slave control wake latency p99 (us) | " << fixed(f.control_wake_us_p99, 1) << " | |\n"
     << "| video frames decoded / dropped | " << fixed(f.frames_decoded, 0) << " / "
     << fixed(f.frames_dropped, 0) << " | |\n"
     << "| video capture to composed p50 (ms) | " << fixed(f.video_latency_ms_p50, 1) << " | |\n"
     << "| CPU, master / slave (%) | " << fixed(f.master_cpu_percent, 1) << " / "
     << fixed(f.slave_cpu_percent, 1) << " | |\n\n"
     << "Every target: " << verdict(allTargetsMet(f)) << ".\n";
  return md.str();
}

}  // namespace tele::soak
