// tele-soak's report (tools/src/soak_report.cpp): memory growth and slope from synthetic RSS
// samples, results.csv's columns, summary.md's verdicts.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "tele/tools/soak_report.hpp"
#include "tele/tools/table.hpp"

using namespace tele::soak;

namespace {

// A series of one sample a second for `n` seconds: `base` kB, plus `per_s` kB each second, plus
// `step` kB from `step_at` s on.
RssSeries series(int n, double base, double per_s, double step = 0.0, double step_at = 1e9) {
  RssSeries s{"tele-master", {}};
  for (int i = 0; i < n; ++i) {
    const double t = i;
    s.samples.push_back({t, base + per_s * t + (t >= step_at ? step : 0.0)});
  }
  return s;
}

SoakFigures goodRun() {
  SoakFigures f;
  f.duration_s = 600;
  f.link_ms = 5.0;
  f.ft_delay_ms_p50 = 5.3;
  f.ft_delay_ms_p99 = 6.2;
  f.ft_samples_lost = 0;
  f.haptic_wake_us_p99 = 88;
  f.bare_wake_us_p99 = 80;
  f.memory = {memoryGrowth(series(600, 100000, 0.0), 60.0)};
  return f;
}

}  // namespace

TEST_CASE("memory growth counts only what comes after the warm-up") {
  // Start-up allocation in the warm-up, flat after it.
  RssSeries s = series(100, 1000, 0.0);
  for (auto& x : s.samples) {
    if (x.t_s < 10) x.kB = 500 + 50 * x.t_s;
  }
  const MemoryGrowth g = memoryGrowth(s, 10.0);
  CHECK(g.samples == 90);
  CHECK(g.warm_kB == 1000);
  CHECK(g.end_kB == 1000);
  CHECK(g.growth_kB == 0);
  CHECK(g.slope_kB_per_min == doctest::Approx(0.0));
}

TEST_CASE("a steady leak and a one-off step both count in the growth") {
  const MemoryGrowth leak = memoryGrowth(series(600, 1000, 2.0), 60.0);  // 2 kB/s
  CHECK(leak.growth_kB == doctest::Approx(2.0 * 539));
  CHECK(leak.slope_kB_per_min == doctest::Approx(120.0));

  const MemoryGrowth step = memoryGrowth(series(600, 1000, 0.0, 132.0, 300.0), 60.0);
  CHECK(step.growth_kB == doctest::Approx(132.0));
  CHECK(step.end_kB == 1132.0);
  CHECK(step.slope_kB_per_min > 0.0);

  // A rise that falls back still counts.
  RssSeries spike = series(100, 1000, 0.0);
  spike.samples[50].kB = 3000;
  CHECK(memoryGrowth(spike, 10.0).growth_kB == 2000);
}

TEST_CASE("too few samples after the warm-up give no figure") {
  const MemoryGrowth g = memoryGrowth(series(10, 1000, 1.0), 9.0);
  CHECK(g.samples == 1);
  CHECK(std::isnan(g.growth_kB));
  CHECK(std::isnan(g.slope_kB_per_min));
}

TEST_CASE("results.csv: one header and one row, memory columns per process, NaN empty") {
  SoakFigures f = goodRun();
  f.video_latency_ms_p50 = kNaN;
  const std::string csv = resultsCsv(f);
  const size_t nl = csv.find('\n');
  REQUIRE(nl != std::string::npos);
  const auto header = tele::tools::parseCsvLine(csv.substr(0, nl));
  const auto row = tele::tools::parseCsvLine(csv.substr(nl + 1, csv.size() - nl - 2));
  REQUIRE(header.size() == row.size());
  auto at = [&](const std::string& name) {
    for (size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return row[i];
    }
    FAIL("no column " << name);
    return std::string();
  };
  CHECK(at("ft_excess_ms_p50") == "0.3");
  CHECK(at("wake_ratio") == "1.1");
  CHECK(at("tele-master_growth_kB") == "0");
  CHECK(at("video_latency_ms_p50").empty());
}

TEST_CASE("summary.md checks each figure against its target") {
  SoakInfo info;
  info.status = "complete";
  info.warmup_s = 60;
  SoakFigures f = goodRun();
  CHECK(allTargetsMet(f));
  std::string md = summaryMd(f, info);
  CHECK(md.find("Every target: met.") != std::string::npos);
  CHECK(md.find("NOT met") == std::string::npos);

  // A leak, a lost sample, a slow haptic loop and a missing figure each fail the run.
  for (int i = 0; i < 4; ++i) {
    CAPTURE(i);
    SoakFigures bad = goodRun();
    if (i == 0) bad.memory = {memoryGrowth(series(600, 100000, 2.0), 60.0)};
    if (i == 1) bad.ft_samples_lost = 1;
    if (i == 2) bad.haptic_wake_us_p99 = 2 * bad.bare_wake_us_p99;
    if (i == 3) bad.ft_delay_ms_p99 = kNaN;
    CHECK_FALSE(allTargetsMet(bad));
    md = summaryMd(bad, info);
    CHECK(md.find("Every target: NOT met.") != std::string::npos);
  }
}
