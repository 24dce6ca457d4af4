// tele-bare-loop: the jitter baseline of this machine.
//
// Runs a tele::PeriodicThread with an empty tick under the requested real-time set-up and reports
// its wake latency (actual wake minus deadline) and missed deadlines. Whatever the master's
// haptic loop shows beyond these figures comes from its own work, not from the kernel or the
// machine.
//
//   tele-bare-loop --rate-hz 1000 --duration 30 --priority 80 --cpus 1 --json bare.json
#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/histogram.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/version.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/realtime.hpp"

namespace {

struct Options {
  double rate_hz = 1000.0;
  double duration_s = 10.0;
  int priority = 80;
  std::string cpus;
  bool enforce = false;
  bool mlock = false;
  std::string json_path;
};

std::string cpusText(const std::vector<int>& cpus) {
  if (cpus.empty()) return "any";
  std::string s;
  for (const int c : cpus) s += (s.empty() ? "" : ",") + std::to_string(c);
  return s;
}

int run(const Options& opt) {
  tele::RealtimeConfig cfg;
  cfg.name = "bare-loop";
  cfg.priority = opt.priority;
  cfg.cpus = tele::parseCpuList(opt.cpus, "--cpus");
  cfg.enforce = opt.enforce;
  const auto period_ns = static_cast<int64_t>(std::llround(1e9 / opt.rate_hz));
  if (period_ns <= 0) throw tele::ConfigError("--rate-hz: too high");

  const bool locked = opt.mlock && tele::lockProcessMemory(opt.enforce);
  tele::PeriodicThread loop(cfg, period_ns,
                            [](const tele::TickInfo&) noexcept { return int64_t{0}; });
  loop.start();
  std::this_thread::sleep_for(std::chrono::nanoseconds(tele::sToNs(opt.duration_s)));
  loop.stop();

  const tele::HistogramSnapshot s = loop.wakeLatencyNs().snapshot();
  const double p50_us = s.percentile(50) / 1e3;
  const double p99_us = s.percentile(99) / 1e3;
  const double p999_us = s.percentile(99.9) / 1e3;
  const double max_us = tele::nsToUs(s.max);
  const tele::RealtimeOutcome& rt = loop.outcome();

  const std::string policy = rt.fifo ? "SCHED_FIFO " + std::to_string(opt.priority) : "SCHED_OTHER";
  const std::string affinity = rt.affinity ? cpusText(cfg.cpus) : "any";
  std::printf("tele-bare-loop: %.0f Hz for %.1f s, %s, affinity %s%s\n", opt.rate_hz,
              opt.duration_s, policy.c_str(), affinity.c_str(), locked ? ", memory locked" : "");
  if (!rt.warning.empty()) std::printf("  not granted: %s\n", rt.warning.c_str());
  std::printf("wake latency (us): p50 %.1f  p99 %.1f  p99.9 %.1f  max %.1f  (%llu ticks)\n", p50_us,
              p99_us, p999_us, max_us, static_cast<unsigned long long>(s.count));
  std::printf("missed deadlines: %llu\n", static_cast<unsigned long long>(loop.missedDeadlines()));

  if (!opt.json_path.empty()) {
    nlohmann::json j;
    j["wake_latency_us"] = {{"p50", p50_us}, {"p99", p99_us},          {"p999", p999_us},
                            {"max", max_us}, {"mean", s.mean() / 1e3}, {"count", s.count}};
    j["missed_deadlines"] = loop.missedDeadlines();
    j["fifo"] = rt.fifo;
    j["affinity"] = rt.affinity;
    j["memory_locked"] = locked;
    j["warning"] = rt.warning;
    j["rate_hz"] = opt.rate_hz;
    j["duration_s"] = opt.duration_s;
    j["priority"] = opt.priority;
    j["cpus"] = cfg.cpus;
    tele::writeJsonFile(opt.json_path, j);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  CLI::App app{"Jitter baseline: a periodic real-time thread with an empty tick"};
  app.add_option("--rate-hz", opt.rate_hz, "Loop rate in Hz")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--duration", opt.duration_s, "Run time in s")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--priority", opt.priority, "SCHED_FIFO priority 1..99 (0: SCHED_OTHER)")
      ->check(CLI::Range(0, 99))
      ->capture_default_str();
  app.add_option("--cpus", opt.cpus, "CPUs the loop may run on, e.g. 1, 0,1 or 0-3 (default any)");
  app.add_flag("--enforce", opt.enforce, "Fail instead of running on when a request is refused");
  app.add_flag("--mlock", opt.mlock, "Lock the process memory first (mlockall)");
  app.add_option("--json", opt.json_path, "Also write the results as JSON to this file");
  app.set_version_flag("--version", tele::versionLine("tele-bare-loop"));
  CLI11_PARSE(app, argc, argv);

  try {
    return run(opt);
  } catch (const tele::Error& e) {
    std::fprintf(stderr, "tele-bare-loop: %s\n", e.what());
    return 1;
  }
}
