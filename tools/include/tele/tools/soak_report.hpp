// tele-soak's arithmetic and files: the memory growth of each process from its resident-memory
// samples, the figures of the run checked against the targets, results.csv and
// summary.md. Kept apart from the tool so that tests/tools can test it without running a session.
//
//   tele::soak::RssSeries slave{"tele-slave", {}};
//   slave.samples.push_back({t_s, rss_kB});                     // once a second
//   const tele::soak::MemoryGrowth g = tele::soak::memoryGrowth(slave, 60.0);
//   if (g.growth_kB < tele::soak::kGrowthMaxKb) ...;
//
// Not real-time.
#pragma once

#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace tele::soak {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The goal for memory growth after the warm-up, per process.
constexpr double kGrowthMaxKb = 1024.0;
// The foundation's FT targets (over the emulated one-way delay) and the haptic wake target.
constexpr double kFtExcessP50MaxMs = 0.7;
constexpr double kFtExcessP99MaxMs = 1.5;
constexpr double kWakeRatioMax = 1.2;

struct RssSample {
  double t_s = 0.0;  // since the session started
  double kB = 0.0;   // VmRSS
};

// One process's resident memory over the run.
struct RssSeries {
  std::string process;  // "tele-slave", ...
  std::vector<RssSample> samples;
};

// Memory growth after the warm-up: `growth_kB` is the largest sample after it minus the first
// sample after it (so a rise that falls back still counts); `slope_kB_per_min` the least-squares
// slope of the same samples (what a steady leak would cost per minute). NaN when fewer than two
// samples come after the warm-up.
struct MemoryGrowth {
  std::string process;
  size_t samples = 0;  // after the warm-up
  double warm_kB = kNaN;
  double end_kB = kNaN;
  double max_kB = kNaN;
  double growth_kB = kNaN;
  double slope_kB_per_min = kNaN;
};
MemoryGrowth memoryGrowth(const RssSeries& s, double warmup_s);

// The figures of one run; NaN for any the metrics lack.
struct SoakFigures {
  double duration_s = kNaN;  // the master's own duration
  double link_ms = 0.0;      // emulated one-way delay towards the master
  double ft_delay_ms_p50 = kNaN;
  double ft_delay_ms_p99 = kNaN;
  double ft_delay_ms_p999 = kNaN;
  double ft_delay_ms_max = kNaN;
  double ft_samples = kNaN;  // taken by the haptic loop (the histogram's count)
  double ft_samples_lost = kNaN;
  double haptic_wake_us_p99 = kNaN;
  double bare_wake_us_p99 = kNaN;
  double control_wake_us_p99 = kNaN;  // the slave's control loop
  double frames_decoded = kNaN;
  double frames_dropped = kNaN;
  double video_latency_ms_p50 = kNaN;
  double master_cpu_percent = kNaN;
  double slave_cpu_percent = kNaN;
  std::vector<MemoryGrowth> memory;

  [[nodiscard]] double ftExcessP50() const { return ft_delay_ms_p50 - link_ms; }
  [[nodiscard]] double ftExcessP99() const { return ft_delay_ms_p99 - link_ms; }
  [[nodiscard]] double wakeRatio() const { return haptic_wake_us_p99 / bare_wake_us_p99; }
};

// results.csv: a header and one row, the memory figures per process as
// <process>_growth_kB, <process>_slope_kB_per_min, ... (empty cells for NaN).
std::string resultsCsv(const SoakFigures& f);

// What summary.md says besides the figures.
struct SoakInfo {
  std::string status;    // "complete", "running", "interrupted ..."
  std::string settings;  // profile, video, link, duration, warm-up
  std::string machine;
  std::string load;  // load average at the start
  std::string started;
  std::string finished;
  std::string command;
  double warmup_s = 0.0;
};

// summary.md: the memory table, the FT and wake figures, each against its target ("met" /
// "NOT met"), and the verdict.
std::string summaryMd(const SoakFigures& f, const SoakInfo& info);

// Whether every target of the run was met (a missing figure counts as not met).
bool allTargetsMet(const SoakFigures& f);

}  // namespace tele::soak
