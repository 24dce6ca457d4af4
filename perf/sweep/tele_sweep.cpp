// tele-sweep: the paper's latency sweep (its section 4.3, Figures 8 and 9), as a user runs it.
//
// For every point of a grid of profile settings (the cross product of its axes, from the
// profile's [sweep] grid and --grid), runs --repeats whole tele-demo sessions (slave, link
// emulator and master processes on loopback) of --duration seconds, then writes one row per
// point, medians over the repeats, to OUT/sweep.csv, and the FT delay against compression rate
// and against frame rate, one line per threading mode, to OUT/fig8_*.svg and OUT/fig9_*.svg.
// Every point's profile is loaded first, so a bad key or value stops the sweep before any run.
//
//   tele-sweep --profile sweep-paper --out out/sweep-paper
//   tele-sweep --grid threading.mode=single,multi --grid video.fps=2,5 --duration 5 --out out/s
//   tele-sweep --profile sweep-paper --dry-run
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include "svg_plot.hpp"
#include "sweep_figures.hpp"
#include "sweep_grid.hpp"
#include "sweep_table.hpp"
#include "tele/config/cli.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/threads/realtime.hpp"
#include "tele/threads/signals.hpp"

extern char** environ;

namespace fs = std::filesystem;
namespace sw = tele::sweep;

namespace {

// What one tele-demo session costs beyond --duration: starting three processes, waiting for
// each to be ready, stopping them and writing the metrics (1.0-1.1 s measured on the 2-CPU VM).
constexpr double kRunOverhead_s = 1.2;
// A run that takes this much longer than --duration is hung; tele-demo's own start-up and
// stop timeouts add up to less.
constexpr double kRunTimeout_s = 120.0;

// "1:02:03" or "2:03".
std::string clockText(double s) {
  const long t = std::lround(std::max(0.0, s));
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%ld:%02ld", t / 60, t % 60);
  return buf;
}

std::string fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string isoNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  localtime_r(&t, &tm);
  char buf[40];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S%z", &tm);
  return buf;
}

std::string hostName() {
  char buf[256] = {};
  return gethostname(buf, sizeof buf - 1) == 0 ? buf : "";
}

// The last non-empty line of a log, for a one-line failure message.
std::string lastLine(const fs::path& path) {
  std::ifstream in(path);
  std::string last;
  for (std::string l; std::getline(in, l);) {
    if (l.find_first_not_of(" \t\r") != std::string::npos) last = l;
  }
  return last;
}

// Writes through a temporary file, so a reader never sees half a table.
void writeText(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << text;
    if (!out.flush()) throw tele::Error("cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

// tele-demo beside this binary (an install), else in the build tree's apps/ (as tele-ft-bench).
fs::path findDemo() {
  const fs::path bin = fs::read_symlink("/proc/self/exe").parent_path();
  for (const fs::path& p : {bin / "tele-demo", bin.parent_path() / "apps" / "tele-demo"}) {
    if (fs::exists(p)) return p;
  }
  throw tele::Error("cannot find tele-demo beside " + bin.string() +
                    " or in the build tree's apps/");
}

struct RunExit {
  int code = 0;  // exit code; 128 + N when killed by signal N
  bool timed_out = false;
};

// Runs `argv` with stdout and stderr into `log` and waits for it. A stop signal to tele-sweep
// is passed on as SIGTERM, so the session ends cleanly with its metrics; so is a hung run.
RunExit runLogged(const std::vector<std::string>& argv, const fs::path& log,
                  tele::StopSignals& stop, double timeout_s) {
  std::vector<char*> cargv;
  for (const auto& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
  cargv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  // The child starts with the signals that tele-sweep blocks (StopSignals) unblocked.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none, stops;
  sigemptyset(&none);
  sigemptyset(&stops);
  sigaddset(&stops, SIGINT);
  sigaddset(&stops, SIGTERM);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &stops);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, cargv[0], &fa, &attr, cargv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) throw tele::Error("cannot start " + argv[0] + ": " + std::strerror(rc));

  // Poll for its end; ask it to stop on a signal or past the deadline, kill it if it will not.
  RunExit e;
  const int64_t deadline = tele::nowNs() + tele::sToNs(timeout_s);
  int64_t kill_at = 0;
  int status = 0;
  while (true) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) throw tele::Error("waitpid: " + std::string(std::strerror(errno)));
    if (kill_at == 0) {
      const bool stopping = stop.wait(0.02);
      e.timed_out = !stopping && tele::nowNs() > deadline;
      if (stopping || e.timed_out) {
        kill(pid, SIGTERM);
        kill_at = tele::nowNs() + tele::sToNs(20.0);
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      if (tele::nowNs() > kill_at) kill(pid, SIGKILL);
    }
  }
  e.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{
      "tele-sweep: runs tele-demo sessions over a grid of profile settings and writes "
      "sweep.csv and the paper's Figures 8 and 9 (FT delay vs compression rate and vs "
      "frame rate) as SVG",
      "tele-sweep"};
  tele::CommonArgs args;
  tele::addCommonOptions(app, args);
  // A sweep writes its own files under --out; one metrics file would mean nothing here.
  app.remove_option(app.get_option("--metrics-out"));
  app.get_option("--duration")->description("Seconds per run (default: sweep.duration_s)");
  std::vector<std::string> grid;
  int repeats = 0;
  std::string out = "out/sweep";
  bool dry_run = false;
  app.add_option("--grid", grid,
                 "An axis key=v1,v2,... over any profile key (repeatable); replaces the "
                 "profile's sweep.grid axis of that key; resolution=WxH,... sets video.width "
                 "and video.height")
      ->take_all()
      ->allow_extra_args(false);
  app.add_option("--repeats", repeats, "Sessions per point (default: sweep.repeats)");
  app.add_option("--out", out, "Directory for sweep.csv, the figures, sweep.json and runs/")
      ->capture_default_str();
  app.add_flag("--dry-run", dry_run, "Print the points and the estimated time, run nothing");

  return tele::runMain(argc, argv, app, [&] {
    // Everything is checked before the first run: settings, axes, and every point's profile.
    const tele::Profile base = args.load();
    if (args.print_profile) {
      std::cout << tele::dumpProfile(base);
      return 0;
    }
    const double duration_s =
        app.get_option("--duration")->count() > 0 ? args.duration_s : base.sweep.duration_s;
    if (duration_s < 0.5) {
      throw tele::ConfigError("--duration must be at least 0.5 s per run (got " +
                              fixed(duration_s, 2) + ")");
    }
    if (app.get_option("--repeats")->count() == 0) repeats = base.sweep.repeats;
    if (repeats < 1 || repeats > 1000) {
      throw tele::ConfigError("--repeats must be 1..1000 (got " + std::to_string(repeats) + ")");
    }
    const std::vector<sw::Axis> axes =
        sw::mergeAxes(sw::parseAxes(base.sweep.grid, base.profile.source + " sweep.grid"),
                      sw::parseAxes(grid, "--grid"));
    const std::vector<sw::Point> points = sw::expandGrid(axes);
    // --set and --threading for every run; each point's axes follow, so they win.
    const std::vector<std::string> base_sets = args.overrides();
    std::vector<tele::Profile> profiles;
    for (const auto& pt : points) {
      try {
        profiles.push_back(tele::loadProfile(args.profile, pt.overrides(base_sets)));
      } catch (const tele::ConfigError& e) {
        throw tele::ConfigError("grid point " + std::to_string(pt.index + 1) + "/" +
                                std::to_string(points.size()) + " (" + pt.describe() +
                                "): " + e.what());
      }
    }

    // The plan, and for a dry run nothing more.
    const size_t total_runs = points.size() * static_cast<size_t>(repeats);
    const double estimate_s = static_cast<double>(total_runs) * (duration_s + kRunOverhead_s);
    std::cout << "tele-sweep: profile " << base.profile.name << " (" << base.profile.source << "), "
              << axes.size() << (axes.size() == 1 ? " axis, " : " axes, ") << points.size()
              << " points x " << repeats << (repeats == 1 ? " repeat" : " repeats") << " x "
              << fixed(duration_s, 1) << " s = " << total_runs << " runs, about "
              << clockText(estimate_s) << "; results in " << out << std::endl;
    if (dry_run) {
      for (const auto& pt : points) std::cout << "  " << pt.name() << "  " << pt.describe() << "\n";
      std::cout << "estimated total: " << total_runs << " runs x (" << fixed(duration_s, 1)
                << " s + ~" << fixed(kRunOverhead_s, 1)
                << " s start and stop) = " << clockText(estimate_s) << " (dry run: nothing started)"
                << std::endl;
      return 0;
    }

    const fs::path demo = findDemo();
    const fs::path out_dir(out);
    fs::create_directories(out_dir / "runs");
    const std::vector<std::string> columns = sw::csvColumns(axes);
    std::vector<sw::Row> rows;

    // The sweep's metadata, written first and again at the end with its outcome.
    nlohmann::json meta = {{"tool", "tele-sweep"},
                           {"profile", args.profile},
                           {"profile_source", base.profile.source},
                           {"sets", base_sets},
                           {"duration_s", duration_s},
                           {"repeats", repeats},
                           {"started", isoNow()},
                           {"finished", nullptr},
                           {"status", "running"},
                           {"tele_demo", demo.string()},
                           {"host",
                            {{"name", hostName()},
                             {"cpus", std::thread::hardware_concurrency()},
                             {"cpus_allowed", tele::onlineCpus().size()}}}};
    meta["grid"] = nlohmann::json::array();
    for (const auto& a : axes) meta["grid"].push_back({{"key", a.key}, {"values", a.values}});
    meta["points"] = nlohmann::json::array();
    for (const auto& pt : points) {
      nlohmann::json j = {{"name", pt.name()}, {"overrides", pt.overrides({})}};
      for (const auto& [k, v] : pt.coords) j["coords"][k] = v;
      for (int r = 0; r < repeats; ++r)
        j["runs"].push_back("runs/" + pt.name() + "_r" + std::to_string(r));
      meta["points"].push_back(j);
    }
    const std::string meta_path = (out_dir / "sweep.json").string();
    tele::writeJsonFile(meta_path, meta);

    // The table and both figures after every point, so a long sweep can be watched.
    auto writeOutputs = [&] {
      writeText(out_dir / "sweep.csv", sw::renderCsv(rows, columns));
      writeText(out_dir / "fig8_ft_delay_vs_compression.svg",
                sw::renderSvg(sw::ftDelayFigure(rows, axes, sw::fig8Spec())));
      writeText(out_dir / "fig9_ft_delay_vs_fps.svg",
                sw::renderSvg(sw::ftDelayFigure(rows, axes, sw::fig9Spec())));
    };
    auto finish = [&](const std::string& status) {
      writeOutputs();
      meta["finished"] = isoNow();
      meta["status"] = status;
      tele::writeJsonFile(meta_path, meta);
    };

    const int64_t t_start = tele::nowNs();
    size_t done = 0;
    for (const auto& pt : points) {
      const tele::Profile& p = profiles[pt.index];
      std::vector<sw::RunMetrics> runs;
      for (int r = 0; r < repeats; ++r) {
        const std::string run_name = pt.name() + "_r" + std::to_string(r);
        const fs::path dir = out_dir / "runs" / run_name;
        const fs::path log = dir / "demo.log";
        fs::remove_all(dir);
        fs::create_directories(dir);
        std::vector<std::string> cmd = {demo.string(), "--profile", args.profile};
        for (const auto& s : pt.overrides(base_sets)) cmd.insert(cmd.end(), {"--set", s});
        cmd.insert(cmd.end(),
                   {"--duration", std::to_string(duration_s), "--metrics-dir", dir.string()});
        const int64_t t_run = tele::nowNs();
        const RunExit e = runLogged(cmd, log, stop, duration_s + kRunTimeout_s);

        // A stop signal ends the sweep with what it has; a failed run ends it with its log.
        if (stop.stopped()) {
          finish("interrupted");
          throw tele::Error("interrupted by signal " + std::to_string(stop.signal()) + " after " +
                            std::to_string(done) + " of " + std::to_string(total_runs) +
                            " runs; partial results in " + out);
        }
        std::string why;
        if (e.timed_out)
          why = "did not finish within " + fixed(duration_s + kRunTimeout_s, 0) + " s";
        else if (e.code != 0)
          why = "tele-demo exited with code " + std::to_string(e.code) + ": " + lastLine(log);
        std::vector<std::string> expected = {"master.json", "slave.json"};
        if (p.link.enabled) expected.emplace_back("link.json");
        for (const auto& f : expected) {
          if (why.empty() && !fs::exists(dir / f)) why = "tele-demo wrote no " + f;
        }
        nlohmann::json master;
        if (why.empty()) {
          try {
            master = tele::readJsonFile((dir / "master.json").string());
          } catch (const tele::Error& err) {
            why = err.what();
          }
        }
        if (!why.empty()) {
          finish("failed: run " + run_name);
          throw tele::Error("run " + run_name + " (" + pt.describe() + ") failed: " + why +
                            "; log: " + log.string());
        }
        runs.push_back(sw::readRunMetrics(master));

        // Progress: this run's FT delay, and the time left at the mean pace so far.
        ++done;
        const double elapsed_s = tele::nsToS(tele::nowNs() - t_start);
        const double eta_s =
            elapsed_s / static_cast<double>(done) * static_cast<double>(total_runs - done);
        const auto& m = runs.back().values;
        std::cout << "[" << done << "/" << total_runs << "] " << run_name << ": FT delay p50 "
                  << fixed(m.at("ft_delay_ms_p50"), 3) << " ms, p99 "
                  << fixed(m.at("ft_delay_ms_p99"), 3) << " ms; run "
                  << fixed(tele::nsToS(tele::nowNs() - t_run), 1) << " s, elapsed "
                  << clockText(elapsed_s) << ", ETA " << clockText(eta_s) << std::endl;
      }
      rows.push_back(sw::makeRow(pt, p, runs));
      writeOutputs();
    }
    finish("complete");
    std::cout << "tele-sweep: " << total_runs << " runs in "
              << clockText(tele::nsToS(tele::nowNs() - t_start)) << "; wrote "
              << (out_dir / "sweep.csv").string() << ", "
              << (out_dir / "fig8_ft_delay_vs_compression.svg").string() << ", "
              << (out_dir / "fig9_ft_delay_vs_fps.svg").string() << std::endl;
    return 0;
  });
}
