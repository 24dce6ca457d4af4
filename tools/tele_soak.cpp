// tele-soak: one long session, to see what a short one cannot: memory that creeps, and the force
// path's and the haptic loop's figures over many minutes.
//
// Runs one tele-demo session (slave, link emulator and master processes on loopback) of
// --duration seconds, by default 10 minutes at 1280x720, 30 fps, JPEG quality 90, with the
// 1 kHz FT stream, on the `default` profile; beside it, at the same time and at the haptic
// thread's priority, tele-bare-loop, the machine's jitter baseline (as tele-ft-bench does).
// Every second it reads the resident memory (VmRSS) of each of the session's processes. At the
// end it reports each process's memory growth after the warm-up (goal: under 1 MB), the FT
// delay figures of the foundation (master.json's ft_delay_ms p50/p99, samples lost) and the
// haptic wake latency p99 against the bare loop's, in OUT/results.csv and OUT/summary.md.
//
//   tele-soak --out out/soak                 # 10 minutes
//   tele-soak --duration 60 --out /tmp/soak  # a smoke run
#include <sched.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <thread>

#include "tele/config/cli.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/threads/signals.hpp"
#include "tele/tools/demo_runner.hpp"
#include "tele/tools/report_text.hpp"
#include "tele/tools/soak_report.hpp"

namespace fs = std::filesystem;
namespace tt = tele::tools;
namespace so = tele::soak;
using nlohmann::json;

namespace {

// The tool's settings, before the user's --set so that a later --set wins: the video
// (1280x720, 30 fps, quality 90), the 1 kHz FT stream, and a link without jitter (the
// foundation's FT figures are stated for it).
const std::vector<std::string> kDefaultSets = {"video.width=1280", "video.height=720",
                                               "video.fps=30",     "video.quality=90",
                                               "fts.rate_hz=1000", "link.jitter_ms=0"};
// The processes whose memory is sampled, as /proc/<pid>/comm names them.
const std::vector<std::string> kProcesses = {"tele-slave", "tele-link", "tele-master", "tele-demo"};

// /proc/<pid>/stat's command name and parent, or false when the process is gone.
bool procStat(pid_t pid, std::string& comm, pid_t& ppid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string s;
  if (!std::getline(in, s)) return false;
  const size_t open = s.find('(');
  const size_t close = s.rfind(')');
  if (open == std::string::npos || close == std::string::npos || close + 4 > s.size()) return false;
  comm = s.substr(open + 1, close - open - 1);
  // After ") " come the state and the parent's pid.
  ppid = static_cast<pid_t>(std::strtol(s.c_str() + close + 4, nullptr, 10));
  return true;
}

// VmRSS of `pid` in kB, or NaN when it is gone.
double rssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::strtod(line.c_str() + 6, nullptr);
  }
  return so::kNaN;
}

// The session's processes: tele-demo, our child, and the three it starts, by name.
std::map<std::string, pid_t> findSession() {
  std::map<pid_t, std::pair<std::string, pid_t>> all;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string comm;
    pid_t ppid = 0;
    const auto pid = static_cast<pid_t>(std::stol(name));
    if (procStat(pid, comm, ppid)) all[pid] = {comm, ppid};
  }
  std::map<std::string, pid_t> found;
  for (const auto& [pid, cp] : all) {
    if (cp.first == "tele-demo" && cp.second == getpid()) found["tele-demo"] = pid;
  }
  if (!found.count("tele-demo")) return found;
  for (const auto& [pid, cp] : all) {
    if (cp.second == found["tele-demo"]) found[cp.first] = pid;
  }
  return found;
}

// Samples the session's memory once a second on its own thread, appending to rss.csv and
// printing a progress line every `progress_s`.
class RssSampler {
 public:
  RssSampler(fs::path csv, double progress_s, double duration_s)
      : csv_path_(std::move(csv)), progress_s_(progress_s), duration_s_(duration_s) {
    for (const auto& p : kProcesses) series_[p].process = p;
    std::ofstream out(csv_path_, std::ios::trunc);
    out << "t_s";
    for (const auto& p : kProcesses) out << "," << p << "_kB";
    out << "\n";
  }
  void start() {
    t0_ns_ = tele::nowNs();
    thread_ = std::thread([this] { loop(); });
  }
  void stop() {
    done_ = true;
    if (thread_.joinable()) thread_.join();
  }
  // After stop().
  [[nodiscard]] std::vector<so::RssSeries> series() const {
    std::vector<so::RssSeries> out;
    for (const auto& p : kProcesses) out.push_back(series_.at(p));
    return out;
  }

 private:
  void loop() {
    std::ofstream out(csv_path_, std::ios::app);
    std::map<std::string, pid_t> pids;
    int64_t next_ns = t0_ns_ + tele::sToNs(1.0);
    double next_progress = progress_s_;
    while (!done_) {
      // Short sleeps, so that stop() returns at once.
      if (tele::nowNs() < next_ns) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        continue;
      }
      next_ns += tele::sToNs(1.0);
      const double t = tele::nsToS(tele::nowNs() - t0_ns_);
      // Look the processes up again until all are there, and after one is gone.
      if (pids.size() < kProcesses.size()) pids = findSession();
      out << tt::fixed(t, 1);
      std::string progress;
      for (const auto& p : kProcesses) {
        const auto it = pids.find(p);
        const double kB = it == pids.end() ? so::kNaN : rssKb(it->second);
        if (std::isfinite(kB)) {
          series_[p].samples.push_back({t, kB});
          out << "," << kB;
        } else {
          if (it != pids.end()) pids.erase(it);
          out << ",";
        }
        const auto& s = series_[p].samples;
        if (!s.empty()) {
          progress += " " + p.substr(5) + " " + tt::fixed(s.back().kB / 1024.0, 1) + " MB (" +
                      (s.back().kB >= s.front().kB ? "+" : "") +
                      tt::fixed(s.back().kB - s.front().kB, 0) + " kB)";
        }
      }
      out << "\n" << std::flush;
      if (t >= next_progress) {
        next_progress += progress_s_;
        std::cout << "  t=" << tt::clockText(t) << " of " << tt::clockText(duration_s_)
                  << ", RSS since the first sample:" << progress << std::endl;
      }
    }
  }

  fs::path csv_path_;
  double progress_s_;
  double duration_s_;
  int64_t t0_ns_ = 0;
  std::atomic<bool> done_{false};
  std::thread thread_;
  std::map<std::string, so::RssSeries> series_;  // written by the thread until stop()
};

double num(const json& j, const std::string& pointer) {
  const json::json_pointer p(pointer);
  return j.contains(p) && j[p].is_number() ? j[p].get<double>() : so::kNaN;
}

std::string machine() {
  std::string model = "model unknown";
  std::ifstream in("/proc/cpuinfo");
  for (std::string l; std::getline(in, l);) {
    if (l.rfind("model name", 0) == 0 && l.find(':') != std::string::npos) {
      model = l.substr(l.find_first_not_of(" \t", l.find(':') + 1));
      break;
    }
  }
  return "host " + tt::hostName() + ", " + std::to_string(tt::allowedCpus()) + " CPUs (" + model +
         ")";
}

}  // namespace

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{
      "tele-soak: one long tele-demo session beside tele-bare-loop; memory growth of each "
      "process, the FT delay and the haptic wake latency against the bare loop",
      "tele-soak"};
  std::string profile = "default";
  std::vector<std::string> user_sets;
  double duration_s = 600.0;
  double warmup_s = -1.0;
  std::string out = "out/soak";
  app.add_option("--profile", profile, "Profile name or .toml path")->capture_default_str();
  app.add_option("--set", user_sets,
                 "Profile override section.key=value (repeatable; after the tool's 1280x720, "
                 "30 fps, quality 90, fts.rate_hz=1000 and link.jitter_ms=0, so it wins)");
  app.add_option("--duration", duration_s, "Seconds of the session")
      ->check(CLI::Range(20.0, 86400.0))
      ->capture_default_str();
  app.add_option("--warmup", warmup_s,
                 "Seconds after the start before memory growth is counted (default: a quarter "
                 "of the duration, at most 60)");
  app.add_option("--out", out, "Directory for results.csv, summary.md, rss.csv and the run")
      ->capture_default_str();

  return tele::runMain(argc, argv, app, [&] {
    if (warmup_s < 0) warmup_s = std::min(60.0, duration_s / 4.0);
    if (warmup_s > duration_s - 10.0) {
      throw tele::ConfigError("--warmup " + tt::fixed(warmup_s, 1) +
                              " s leaves less than 10 s of the " + tt::fixed(duration_s, 1) +
                              " s run to measure");
    }
    std::vector<std::string> sets = kDefaultSets;
    sets.insert(sets.end(), user_sets.begin(), user_sets.end());
    const tele::Profile p = tele::loadProfile(profile, sets);
    const fs::path demo = tt::findDemo();
    // The bare loop is a benchmark: built with TELE_BUILD_PERF, into the build tree's perf/.
    fs::path bare_loop;
    try {
      bare_loop = tt::findProgram("tele-bare-loop", "perf");
    } catch (const tele::Error& e) {
      throw tele::Error(std::string(e.what()) + " (a benchmark: build with TELE_BUILD_PERF=ON)");
    }

    so::SoakInfo info;
    info.warmup_s = warmup_s;
    info.settings =
        "profile " + p.profile.name + " (" + p.profile.source + "), video " +
        std::to_string(p.video.width) + "x" + std::to_string(p.video.height) + " JPEG q" +
        std::to_string(p.video.quality) + " at " + tt::fixed(p.video.fps, 1) + " fps, FT at " +
        tt::fixed(p.fts.rate_hz, 0) + " Hz, link " +
        (p.link.enabled ? tt::fixed(p.link.to_master.delay_ms, 2) + " ms one way, jitter " +
                              tt::fixed(p.link.to_master.jitter_ms, 2) + " ms"
                        : std::string("off (direct)")) +
        ", " + tt::clockText(duration_s) + " (warm-up " + tt::fixed(warmup_s, 0) + " s)";
    info.machine = machine();
    info.load = tt::loadAverage();
    info.started = tt::isoNow();
    info.status = "running";
    info.command = tt::commandLine(argc, argv);

    const fs::path out_dir(out);
    fs::create_directories(out_dir);
    const fs::path run_dir = out_dir / "run";
    const fs::path bare_dir = out_dir / "bare";
    fs::remove_all(bare_dir);
    fs::create_directories(bare_dir);
    std::string sets_text;
    for (const auto& s : sets) sets_text += " --set " + s;
    std::cout << "tele-soak: " << info.settings << ";" << sets_text << "\n  results in " << out
              << std::endl;

    // The bare loop beside the session, a second longer (the session takes about that to
    // start), on its own thread with its own StopSignals (as tele-window-bench does).
    const double bare_s = duration_s + 1.0;
    const std::vector<std::string> bare = {bare_loop.string(),
                                           "--duration",
                                           std::to_string(bare_s),
                                           "--priority",
                                           std::to_string(p.threading.haptic_priority),
                                           "--json",
                                           (bare_dir / "bare.json").string()};
    tt::RunExit bare_exit;
    std::string bare_error;
    std::thread bare_thread([&] {
      tele::StopSignals bare_stop;
      try {
        bare_exit =
            tt::runLogged(bare, bare_dir / "bare.log", bare_stop, bare_s + tt::kRunTimeout_s);
      } catch (const std::exception& e) {
        bare_error = e.what();
      }
    });
    RssSampler sampler(out_dir / "rss.csv", std::min(60.0, duration_s / 4.0), duration_s);
    sampler.start();
    const tt::DemoSession session{profile, sets, duration_s, run_dir, p.link.enabled, {}};
    tt::DemoResult r;
    try {
      r = tt::runDemoSession(demo, session, stop);
    } catch (const std::exception& e) {
      r.failure = e.what();
    }
    sampler.stop();
    // A stop signal for us stops the bare loop too.
    if (stop.stopped()) kill(getpid(), stop.signal());
    bare_thread.join();

    // The figures, whatever happened, so that an interrupted run still leaves its memory data.
    so::SoakFigures f;
    f.link_ms = p.link.enabled ? p.link.to_master.delay_ms : 0.0;
    for (const auto& s : sampler.series()) {
      if (s.process != "tele-demo" || !s.samples.empty())
        f.memory.push_back(so::memoryGrowth(s, warmup_s));
    }
    const json& m = r.master;
    if (m.is_object()) {
      f.duration_s = num(m, "/duration_s");
      f.ft_delay_ms_p50 = num(m, "/ft_delay_ms/p50");
      f.ft_delay_ms_p99 = num(m, "/ft_delay_ms/p99");
      f.ft_delay_ms_p999 = num(m, "/ft_delay_ms/p999");
      f.ft_delay_ms_max = num(m, "/ft_delay_ms/max");
      f.ft_samples = num(m, "/ft_delay_ms/count");
      f.ft_samples_lost = num(m, "/ft_samples_lost");
      f.haptic_wake_us_p99 = num(m, "/haptic_wake_latency_us/p99");
      f.frames_decoded = num(m, "/frames_decoded");
      f.frames_dropped = num(m, "/frames_dropped");
      f.video_latency_ms_p50 = num(m, "/video_latency_ms/p50");
      f.master_cpu_percent = num(m, "/master_cpu_percent");
    }
    if (fs::exists(run_dir / "slave.json")) {
      const json s = tele::readJsonFile((run_dir / "slave.json").string());
      f.control_wake_us_p99 = num(s, "/control_wake_latency_us/p99");
      f.slave_cpu_percent = num(s, "/cpu_percent");
    }
    if (fs::exists(bare_dir / "bare.json")) {
      f.bare_wake_us_p99 =
          num(tele::readJsonFile((bare_dir / "bare.json").string()), "/wake_latency_us/p99");
    }

    std::string failure;
    if (r.interrupted) {
      failure = "interrupted by signal " + std::to_string(stop.signal());
    } else if (!r.failure.empty()) {
      failure = "the session failed: " + r.failure + "; log: " + r.log.string();
    } else if (!bare_error.empty() || bare_exit.timed_out || !bare_exit.status.ok()) {
      failure = "tele-bare-loop failed: " +
                (bare_error.empty() ? tt::lastLine(bare_dir / "bare.log") : bare_error);
    }
    info.finished = tt::isoNow();
    info.status = failure.empty() ? "complete" : failure;
    tt::writeText(out_dir / "results.csv", so::resultsCsv(f));
    const std::string summary = so::summaryMd(f, info);
    tt::writeText(out_dir / "summary.md", summary);
    if (!failure.empty()) throw tele::Error(failure + "; partial results in " + out);
    std::cout << "\n"
              << summary << "\nwrote " << (out_dir / "summary.md").string()
              << ", results.csv and rss.csv" << std::endl;
    return 0;
  });
}
