// tele-ft-bench: the force path figures of the foundation, measured as a user runs them.
//
// Each repeat runs a whole tele-demo session (slave, link emulator and master processes on
// loopback) and, beside it at the same time and priority, tele-bare-loop: the bare
// clock_nanosleep 1 kHz loop that is the machine's jitter baseline. It reports, per run and as
// medians over the runs, the FT delay percentiles against the emulated one-way delay, samples
// lost, and the haptic thread's wake latency p99 against the bare loop's.
//
//   tele-ft-bench --repeats 5 --duration 20 --set link.jitter_ms=0 --out out/ft-bench
#include <signal.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "tele/config/profile.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/core/version.hpp"
#include "tele/process/process.hpp"

namespace fs = std::filesystem;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0.0 : (n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2);
}

// A session that takes this much longer than --duration is hung; tele-demo's own start-up and
// stop timeouts add up to less.
constexpr double kRunTimeout_s = 120.0;

// Waits for `p` up to `timeout_s`, stopping it past that; "" when it exited with code 0, else
// what went wrong.
std::string waitFor(tele::Process& p, double timeout_s) {
  if (const auto st = p.wait(timeout_s)) return st->ok() ? "" : p.name() + " " + st->describe();
  p.stop(SIGTERM, 20.0);
  return p.name() + " did not finish within " + std::to_string(timeout_s) + " s";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tele-ft-bench: FT delay and haptic wake latency against the bare-loop baseline"};
  std::string profile = "default";
  std::vector<std::string> sets;
  int repeats = 3;
  double duration_s = 20.0;
  std::string out = "out/ft-bench";
  app.add_option("--profile", profile, "Profile name or path")->capture_default_str();
  app.add_option("--set", sets, "Profile override section.key=value (repeatable)");
  app.add_option("--repeats", repeats, "Sessions to run")->check(CLI::Range(1, 100));
  app.add_option("--duration", duration_s, "Seconds per session")->check(CLI::Range(2.0, 3600.0));
  app.add_option("--out", out, "Directory for the runs and results.csv")->capture_default_str();
  app.set_version_flag("--version", tele::versionLine("tele-ft-bench"));
  CLI11_PARSE(app, argc, argv);

  try {
    const tele::Profile p = tele::loadProfile(profile, sets);
    const fs::path bin = fs::read_symlink("/proc/self/exe").parent_path();
    const fs::path apps = bin.parent_path() / "apps";
    const double link_ms = p.link.enabled ? p.link.to_master.delay_ms : 0.0;
    fs::create_directories(out);
    std::ofstream csv(fs::path(out) / "results.csv");
    csv << "run,ft_delay_ms_p50,ft_delay_ms_p99,ft_excess_ms_p50,ft_excess_ms_p99,ft_samples_lost,"
           "haptic_wake_us_p99,bare_wake_us_p99,wake_ratio_p99\n";
    std::vector<double> p50s, p99s, ratios, haptic99, bare99;
    uint64_t lost_total = 0;
    for (int r = 0; r < repeats; ++r) {
      const fs::path dir = fs::path(out) / ("run" + std::to_string(r));
      fs::create_directories(dir);
      std::vector<std::string> demo = {
          (apps / "tele-demo").string(), "--profile",     profile,     "--duration",
          std::to_string(duration_s),    "--metrics-dir", dir.string()};
      for (const auto& s : sets) demo.insert(demo.end(), {"--set", s});
      const std::vector<std::string> bare = {(bin / "tele-bare-loop").string(),
                                             "--duration",
                                             std::to_string(duration_s + 1.0),
                                             "--priority",
                                             std::to_string(p.threading.haptic_priority),
                                             "--json",
                                             (dir / "bare.json").string()};
      // Both at once: the baseline sees the same machine load as the haptic thread. tele-demo's
      // output goes to demo.out, the bare loop's is not needed; errors reach the terminal.
      tele::SpawnOptions bare_out;
      bare_out.out = tele::Output::discard();
      tele::Process bare_loop(bare, bare_out);
      tele::SpawnOptions demo_out;
      demo_out.out = tele::Output::file((dir / "demo.out").string());
      tele::Process session(demo, demo_out);
      const std::string demo_failure = waitFor(session, duration_s + kRunTimeout_s);
      const std::string bare_failure = waitFor(bare_loop, duration_s + kRunTimeout_s);
      if (!demo_failure.empty() || !bare_failure.empty()) {
        throw tele::Error("run " + std::to_string(r) + " failed (" +
                          (demo_failure.empty() ? bare_failure : demo_failure) + "); see " +
                          dir.string());
      }
      const auto m = tele::readJsonFile((dir / "master.json").string());
      const auto b = tele::readJsonFile((dir / "bare.json").string());
      const double p50 = m["ft_delay_ms"]["p50"], p99 = m["ft_delay_ms"]["p99"];
      const double h99 = m["haptic_wake_latency_us"]["p99"], b99 = b["wake_latency_us"]["p99"];
      const uint64_t lost = m["ft_samples_lost"];
      lost_total += lost;
      p50s.push_back(p50);
      p99s.push_back(p99);
      haptic99.push_back(h99);
      bare99.push_back(b99);
      ratios.push_back(h99 / b99);
      csv << r << "," << p50 << "," << p99 << "," << p50 - link_ms << "," << p99 - link_ms << ","
          << lost << "," << h99 << "," << b99 << "," << h99 / b99 << "\n";
      std::cout << "run " << r << ": FT delay p50 " << p50 << " ms (+" << p50 - link_ms << "), p99 "
                << p99 << " ms (+" << p99 - link_ms << "), lost " << lost << "; wake p99 haptic "
                << h99 << " us, bare " << b99 << " us, ratio " << h99 / b99 << std::endl;
    }
    std::cout << "median of " << repeats << " runs (link " << link_ms
              << " ms one way): FT delay p50 +" << median(p50s) - link_ms << " ms, p99 +"
              << median(p99s) - link_ms << " ms; lost " << lost_total << "; wake p99 haptic "
              << median(haptic99) << " us vs bare " << median(bare99) << " us, ratio "
              << median(ratios) << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "tele-ft-bench: " << e.what() << "\n";
    return 1;
  }
}
