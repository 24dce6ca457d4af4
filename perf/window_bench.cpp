// tele-window-bench: the operator window's frame rate, and the force path beside it, against the
// same sessions run headless.
//
// Each repeat runs two whole tele-demo sessions (slave, link emulator and master processes on
// loopback): one headless and one with the operator window (--gui), in alternating order from
// one repeat to the next so that a drift of the machine falls on both modes alike. Beside each
// session, at the same time and at the haptic thread's priority, runs tele-bare-loop, the
// machine's jitter baseline, as tele-ft-bench does. Writes one row per session to
// OUT/results.csv and the medians per mode, checked against the targets, to
// OUT/summary.md and stdout, both again after every session. Needs an X display:
//
//   xvfb-run -a -s "-screen 0 1920x1080x24 -noreset" tele-window-bench --repeats 3 --duration 20
#include <sched.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "tele/config/cli.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/threads/signals.hpp"
#include "tele/tools/demo_runner.hpp"
#include "tele/tools/report_text.hpp"
#include "tele/tools/table.hpp"

namespace fs = std::filesystem;
namespace tt = tele::tools;
using nlohmann::json;
using tt::clockText;
using tt::fixed;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr const char* kXvfb = "xvfb-run -a -s \"-screen 0 1920x1080x24 -noreset\"";
// The tool's settings, applied before the user's --set so that a later --set wins: a link
// without jitter (the foundation's FT figures are stated for it) and 30 fps video.
const std::vector<std::string> kDefaultSets = {"link.jitter_ms=0", "video.fps=30"};

// The targets.
constexpr double kWindowFpsMin = 55.0;
constexpr double kFtExcessP50MaxMs = 0.7;
constexpr double kFtExcessP99MaxMs = 1.5;
constexpr double kWakeRatioMax = 1.2;

// results.csv's columns after run and mode, in order; a figure a session lacks (the window's in
// a headless one) is an empty cell.
const std::vector<std::string> kColumns = {"fps_median",
                                           "frame_interval_ms_p99",
                                           "draw_ms_p50",
                                           "video_frames_shown",
                                           "frames_decoded",
                                           "frames_dropped",
                                           "superseded_before_display",
                                           "video_to_screen_ms_p50",
                                           "video_latency_ms_p50",
                                           "ft_delay_ms_p50",
                                           "ft_delay_ms_p99",
                                           "ft_excess_ms_p50",
                                           "ft_excess_ms_p99",
                                           "ft_samples_lost",
                                           "haptic_wake_us_p99",
                                           "bare_wake_us_p99",
                                           "wake_ratio",
                                           "master_cpu_percent"};

// What every session shares.
struct Bench {
  fs::path demo;
  fs::path bare_loop;
  std::string profile;
  std::vector<std::string> sets;  // the tool's, then the user's
  double duration_s = 0.0;
  double window_fps = 0.0;
  int haptic_priority = 0;
  bool expect_link = true;
  double link_ms = 0.0;  // the emulated one-way delay towards the master
};

struct Session {
  std::string mode;  // "headless" or "gui"
  int repeat = 0;
  fs::path dir;
  [[nodiscard]] std::string name() const { return mode + "_r" + std::to_string(repeat); }
};

struct Outcome {
  bool interrupted = false;
  int signal = 0;
  std::string failure;  // one line; empty when the session and the bare loop succeeded
  json master;
  json bare;
  double wall_s = 0.0;
};

struct Row {
  std::string mode;
  int repeat = 0;
  std::map<std::string, double> v;  // by column; NaN when the session lacks the figure
  std::string renderer;             // the GL renderer, gui sessions only
  int width = 0;
  int height = 0;
};

// The number at `pointer` in `j`, or NaN when it is missing or not a number.
double num(const json& j, const std::string& pointer) {
  const json::json_pointer p(pointer);
  return j.contains(p) && j[p].is_number() ? j[p].get<double>() : kNaN;
}

// The first line of `path` starting with `key`, after its ':' (for /proc/cpuinfo).
std::string procField(const std::string& path, const std::string& key) {
  std::ifstream in(path);
  for (std::string l; std::getline(in, l);) {
    if (l.rfind(key, 0) != 0) continue;
    const size_t colon = l.find(':');
    return colon == std::string::npos ? l : l.substr(l.find_first_not_of(" \t", colon + 1));
  }
  return "";
}

// One session beside tele-bare-loop. Each of the two runs waits for stop signals with its own
// StopSignals (one per thread, so neither reads the other's state); a signal taken by one is
// raised again for the other, so that both children end cleanly on Ctrl-C.
Outcome runSession(const Bench& b, const Session& s, tele::StopSignals& stop) {
  tt::DemoSession demo{b.profile, b.sets, b.duration_s, s.dir, b.expect_link, {}};
  if (s.mode == "gui") demo.args = {"--gui", "--window-fps", std::to_string(b.window_fps)};
  // The bare loop runs a second longer than the session, which takes about that to start; its
  // output goes beside the session's (runDemoSession empties the directory first, so it is
  // made here and the bare loop starts once the session has started too).
  const double bare_s = b.duration_s + 1.0;
  const fs::path bare_dir = s.dir.string() + "-bare";
  fs::remove_all(bare_dir);
  fs::create_directories(bare_dir);
  const std::vector<std::string> bare = {b.bare_loop.string(),
                                         "--duration",
                                         std::to_string(bare_s),
                                         "--priority",
                                         std::to_string(b.haptic_priority),
                                         "--json",
                                         (bare_dir / "bare.json").string()};

  // Both at once: the baseline sees the same machine load as the haptic thread.
  std::atomic<bool> demo_stopped{false};
  std::atomic<bool> bare_stopped{false};
  std::atomic<int> bare_signal{0};
  tt::RunExit bare_exit;
  std::string bare_error;
  std::thread bare_thread([&] {
    tele::StopSignals bare_stop;
    try {
      bare_exit = tt::runLogged(bare, bare_dir / "bare.log", bare_stop, bare_s + tt::kRunTimeout_s);
    } catch (const std::exception& e) {
      bare_error = e.what();
    }
    if (bare_stop.stopped()) {
      bare_signal = bare_stop.signal();
      bare_stopped = true;
      if (!demo_stopped) kill(getpid(), bare_stop.signal());
    }
  });
  Outcome o;
  tt::DemoResult r;
  try {
    r = tt::runDemoSession(b.demo, demo, stop);
  } catch (const std::exception& e) {
    r.failure = e.what();
  }
  o.wall_s = r.wall_s;
  if (stop.stopped()) {
    demo_stopped = true;
    if (!bare_stopped) kill(getpid(), stop.signal());
  }
  bare_thread.join();

  // A stop signal ends the bench with what it has, whatever this session left.
  if (stop.stopped() || bare_stopped) {
    o.interrupted = true;
    o.signal = stop.stopped() ? stop.signal() : bare_signal.load();
    return o;
  }
  // Otherwise both must have ended by themselves, with every metrics file written.
  const fs::path bare_log = bare_dir / "bare.log";
  if (!r.failure.empty()) {
    o.failure = r.failure + "; log: " + r.log.string();
  } else if (!bare_error.empty()) {
    o.failure = bare_error;
  } else if (bare_exit.timed_out || !bare_exit.status.ok()) {
    o.failure =
        "tele-bare-loop " +
        (bare_exit.timed_out ? std::string("did not finish") : bare_exit.status.describe()) + ": " +
        tt::lastLine(bare_log) + "; log: " + bare_log.string();
  }
  if (!o.failure.empty()) return o;
  o.master = r.master;
  try {
    o.bare = tele::readJsonFile((bare_dir / "bare.json").string());
  } catch (const tele::Error& e) {
    o.failure = e.what();
    return o;
  }
  // The figures every row needs, and the window's in a gui session.
  for (const char* p : {"/ft_delay_ms/p50", "/ft_delay_ms/p99", "/haptic_wake_latency_us/p99"}) {
    if (o.failure.empty() && !std::isfinite(num(o.master, p)))
      o.failure = "master.json has no " + std::string(p);
  }
  if (o.failure.empty() && !std::isfinite(num(o.bare, "/wake_latency_us/p99")))
    o.failure = "bare.json has no /wake_latency_us/p99";
  if (o.failure.empty() && s.mode == "gui" && !(num(o.master, "/window/frames") > 0))
    o.failure = "master.json has no window frames (was the window open?)";
  return o;
}

Row readRow(const Bench& b, const Session& s, const Outcome& o) {
  Row r;
  r.mode = s.mode;
  r.repeat = s.repeat;
  static const std::vector<std::pair<std::string, std::string>> kFromMaster = {
      {"fps_median", "/window/fps_median"},
      {"frame_interval_ms_p99", "/window/frame_interval_ms/p99"},
      {"draw_ms_p50", "/window/draw_ms/p50"},
      {"video_frames_shown", "/window/video_frames_shown"},
      {"frames_decoded", "/frames_decoded"},
      {"frames_dropped", "/frames_dropped"},
      {"superseded_before_display", "/video/dropped/superseded_before_display"},
      {"video_to_screen_ms_p50", "/window/video_to_screen_ms/p50"},
      {"video_latency_ms_p50", "/video_latency_ms/p50"},
      {"ft_delay_ms_p50", "/ft_delay_ms/p50"},
      {"ft_delay_ms_p99", "/ft_delay_ms/p99"},
      {"ft_samples_lost", "/ft_samples_lost"},
      {"haptic_wake_us_p99", "/haptic_wake_latency_us/p99"},
      {"master_cpu_percent", "/master_cpu_percent"}};
  for (const auto& [column, pointer] : kFromMaster) r.v[column] = num(o.master, pointer);
  r.v["ft_excess_ms_p50"] = r.v["ft_delay_ms_p50"] - b.link_ms;
  r.v["ft_excess_ms_p99"] = r.v["ft_delay_ms_p99"] - b.link_ms;
  r.v["bare_wake_us_p99"] = num(o.bare, "/wake_latency_us/p99");
  r.v["wake_ratio"] = r.v["haptic_wake_us_p99"] / r.v["bare_wake_us_p99"];
  if (o.master.contains("window")) {
    const json& w = o.master["window"];
    r.renderer = w.value("renderer", "");
    r.width = w.value("width", 0);
    r.height = w.value("height", 0);
  }
  return r;
}

std::string csvOf(const std::vector<Row>& rows) {
  std::ostringstream out;
  out << "run,mode";
  for (const auto& c : kColumns) out << "," << c;
  out << "\n";
  for (const auto& r : rows) {
    out << r.repeat << "," << r.mode;
    for (const auto& c : kColumns) {
      out << ",";
      if (std::isfinite(r.v.at(c))) out << r.v.at(c);
    }
    out << "\n";
  }
  return out.str();
}

// A figure of the summary: the median of a column per mode, or (lost samples) the sum.
struct Figure {
  std::string column;
  std::string label;
  int decimals;
  bool sum = false;
};

// A target: at least or at most `limit`, checked in the modes it names.
struct Target {
  std::string column;
  bool at_least;
  double limit;
  bool headless;  // checked in the headless runs too (the window's only in the gui runs)
  std::string text;
};

const std::vector<Figure> kFigures = {
    {"fps_median", "window frame rate, median (fps)", 1},
    {"frame_interval_ms_p99", "window frame interval p99 (ms)", 1},
    {"draw_ms_p50", "window draw p50 (ms)", 2},
    {"video_frames_shown", "camera frames shown in the window", 0},
    {"video_to_screen_ms_p50", "camera capture to screen p50 (ms)", 1},
    {"frames_decoded", "camera frames decoded", 0},
    {"frames_dropped", "camera frames dropped", 0},
    {"superseded_before_display", "superseded before display", 0},
    {"video_latency_ms_p50", "camera capture to composed p50 (ms)", 1},
    {"ft_delay_ms_p50", "FT delay p50 (ms)", 3},
    {"ft_delay_ms_p99", "FT delay p99 (ms)", 3},
    {"ft_excess_ms_p50", "FT delay over the link, p50 (ms)", 3},
    {"ft_excess_ms_p99", "FT delay over the link, p99 (ms)", 3},
    {"ft_samples_lost", "FT samples lost (sum over the runs)", 0, true},
    {"haptic_wake_us_p99", "haptic wake latency p99 (us)", 0},
    {"bare_wake_us_p99", "bare loop wake latency p99 (us)", 0},
    {"wake_ratio", "wake p99 ratio, haptic / bare", 2},
    {"master_cpu_percent", "master CPU (%)", 1}};

const std::vector<Target> kTargets = {
    {"fps_median", true, kWindowFpsMin, false, ">= " + fixed(kWindowFpsMin, 0) + " fps"},
    {"ft_excess_ms_p50", false, kFtExcessP50MaxMs, true,
     "<= " + fixed(kFtExcessP50MaxMs, 1) + " ms"},
    {"ft_excess_ms_p99", false, kFtExcessP99MaxMs, true,
     "<= " + fixed(kFtExcessP99MaxMs, 1) + " ms"},
    {"ft_samples_lost", false, 0.0, true, "0"},
    {"wake_ratio", false, kWakeRatioMax, true, "<= " + fixed(kWakeRatioMax, 1)}};

// The columns whose gui - headless difference the summary shows.
const std::set<std::string> kDifferences = {"ft_excess_ms_p50", "ft_excess_ms_p99", "wake_ratio"};

double aggregate(const std::vector<Row>& rows, const std::string& mode, const Figure& f) {
  std::vector<double> v;
  double total = 0.0;
  for (const auto& r : rows) {
    if (r.mode != mode || !std::isfinite(r.v.at(f.column))) continue;
    v.push_back(r.v.at(f.column));
    total += r.v.at(f.column);
  }
  if (v.empty()) return kNaN;
  return f.sum ? total : tt::median(v);
}

const Figure& figureOf(const std::string& column) {
  return *std::find_if(kFigures.begin(), kFigures.end(),
                       [&](const Figure& f) { return f.column == column; });
}

const Target* targetOf(const std::string& column) {
  for (const auto& t : kTargets) {
    if (t.column == column) return &t;
  }
  return nullptr;
}

bool meets(const Target& t, double v) {
  return std::isfinite(v) && (t.at_least ? v >= t.limit : v <= t.limit);
}

// What summary.md says besides the table: the settings, the machine and the run's state.
struct SummaryInfo {
  std::string settings;  // profile, video, link, window rate, duration, repeats
  std::string machine;   // host, CPUs, CPU model
  std::string load;      // load average at the start
  std::string started;
  std::string finished;  // empty while running
  std::string status;
  std::string command;
  int sessions_planned = 0;
};

std::string summaryOf(const std::vector<Row>& rows, const SummaryInfo& info) {
  int n_headless = 0;
  int n_gui = 0;
  std::set<std::string> renderers;
  std::set<std::string> sizes;
  for (const auto& r : rows) {
    (r.mode == "gui" ? n_gui : n_headless)++;
    if (!r.renderer.empty()) renderers.insert(r.renderer);
    if (r.width > 0) sizes.insert(std::to_string(r.width) + "x" + std::to_string(r.height));
  }
  auto joined = [](const std::set<std::string>& s) {
    std::string t;
    for (const auto& x : s) t += (t.empty() ? "" : "; ") + x;
    return t.empty() ? std::string("(no gui run yet)") : t;
  };

  std::ostringstream md;
  md << "# tele-window-bench\n\n"
     << "The operator window's frame rate with the camera stream on, and the force path beside "
        "it, against the same sessions run headless; each session beside tele-bare-loop.\n\n"
     << "- status: " << info.status << " (" << rows.size() << " of " << info.sessions_planned
     << " sessions)\n"
     << "- settings: " << info.settings << "\n"
     << "- machine: " << info.machine << "; load average at the start " << info.load << "\n"
     << "- GL renderer (gui runs): " << joined(renderers) << "; window " << joined(sizes) << "\n"
     << "- started " << info.started << (info.finished.empty() ? "" : ", finished " + info.finished)
     << "\n"
     << "- command: `" << info.command << "`\n\n"
     << "Medians over the runs (" << n_headless << " headless, " << n_gui
     << " gui); each figure with a target is checked against it.\n\n"
     << "| figure | headless | gui | gui - headless | target |\n"
     << "| --- | ---: | ---: | ---: | --- |\n";
  for (const auto& f : kFigures) {
    const double h = aggregate(rows, "headless", f);
    const double g = aggregate(rows, "gui", f);
    const Target* t = targetOf(f.column);
    auto cell = [&](double v, bool checked) {
      if (!std::isfinite(v)) return std::string("-");
      const std::string c = fixed(v, f.decimals);
      return t && checked ? c + (meets(*t, v) ? " met" : " NOT met") : c;
    };
    const bool both = std::isfinite(h) && std::isfinite(g);
    md << "| " << f.label << " | " << cell(h, t && t->headless) << " | " << cell(g, true) << " | "
       << (kDifferences.count(f.column) && both ? (g >= h ? "+" : "") + fixed(g - h, f.decimals)
                                                : std::string(""))
       << " | " << (t ? t->text : "") << " |\n";
  }

  // The verdicts: every target of the mode, a missing figure counting as not met.
  auto verdict = [&](const std::string& mode, int runs) {
    if (runs == 0) return std::string("no ") + mode + " run yet";
    std::string missed;
    for (const auto& t : kTargets) {
      if (mode == "headless" && !t.headless) continue;
      const Figure& f = figureOf(t.column);
      const double v = aggregate(rows, mode, f);
      if (!meets(t, v))
        missed += (missed.empty() ? "" : ", ") + f.label + " " + fixed(v, f.decimals);
    }
    return missed.empty() ? std::string("met") : "NOT met: " + missed;
  };
  md << "\nThe issue's figure, the window at >= " << fixed(kWindowFpsMin, 0)
     << " fps median while the FT figures hold (over the link p50 <= "
     << fixed(kFtExcessP50MaxMs, 1) << " ms, p99 <= " << fixed(kFtExcessP99MaxMs, 1)
     << " ms, no sample lost, wake ratio <= " << fixed(kWakeRatioMax, 1)
     << "): " << verdict("gui", n_gui)
     << ".\n\nThe same FT figures in the headless runs: " << verdict("headless", n_headless)
     << ".\n";
  return md.str();
}

}  // namespace

int main(int argc, char** argv) {
  tele::StopSignals stop;
  CLI::App app{
      "tele-window-bench: the operator window's frame rate and the FT path beside it, gui "
      "against headless tele-demo sessions, each beside tele-bare-loop",
      "tele-window-bench"};
  std::string profile = "default";
  std::vector<std::string> user_sets;
  int repeats = 3;
  double duration_s = 20.0;
  std::string out = "out/window-bench";
  double window_fps = 60.0;
  app.add_option("--profile", profile, "Profile name or .toml path")->capture_default_str();
  app.add_option("--set", user_sets,
                 "Profile override section.key=value (repeatable; after the tool's "
                 "link.jitter_ms=0 and video.fps=30, so it wins)");
  app.add_option("--repeats", repeats, "Repeats, each a headless and a gui session")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_option("--duration", duration_s, "Seconds per session")
      ->check(CLI::Range(2.0, 3600.0))
      ->capture_default_str();
  app.add_option("--out", out, "Directory for results.csv, summary.md and runs/")
      ->capture_default_str();
  app.add_option("--window-fps", window_fps, "The window's frame rate (0: as fast as it draws)")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();

  return tele::runMain(argc, argv, app, [&] {
    // The gui sessions need an X display; say how to get one before anything runs.
    if (!std::getenv("DISPLAY")) {
      std::cerr << "tele-window-bench: DISPLAY is not set and the gui sessions need an X display; "
                   "run it under "
                << kXvfb << " tele-window-bench ...\n";
      return 2;
    }
    std::vector<std::string> sets = kDefaultSets;
    sets.insert(sets.end(), user_sets.begin(), user_sets.end());
    const tele::Profile p = tele::loadProfile(profile, sets);
    const fs::path bare_loop = fs::read_symlink("/proc/self/exe").parent_path() / "tele-bare-loop";
    if (!fs::exists(bare_loop)) throw tele::Error("cannot find " + bare_loop.string());
    const Bench b{tt::findDemo(),
                  bare_loop,
                  profile,
                  sets,
                  duration_s,
                  window_fps,
                  p.threading.haptic_priority,
                  p.link.enabled,
                  p.link.enabled ? p.link.to_master.delay_ms : 0.0};

    // What is used, as the summary will say it.
    const std::string link = p.link.enabled
                                 ? fixed(p.link.to_master.delay_ms, 2) + " ms one way, jitter " +
                                       fixed(p.link.to_master.jitter_ms, 2) + " ms"
                                 : std::string("off (direct)");
    SummaryInfo info;
    info.settings = "profile " + p.profile.name + " (" + p.profile.source + "), video " +
                    std::to_string(p.video.width) + "x" + std::to_string(p.video.height) +
                    " JPEG q" + std::to_string(p.video.quality) + " at " + fixed(p.video.fps, 1) +
                    " fps, link " + link + ", window at " +
                    (window_fps > 0 ? fixed(window_fps, 0) + " fps" : std::string("full speed")) +
                    ", " + fixed(duration_s, 1) + " s per session, " + std::to_string(repeats) +
                    (repeats == 1 ? " repeat" : " repeats");
    const std::string cpu = procField("/proc/cpuinfo", "model name");
    info.machine = "host " + tt::hostName() + ", " + std::to_string(tt::allowedCpus()) + " CPUs (" +
                   (cpu.empty() ? std::string("model unknown") : cpu) + ")";
    info.load = tt::loadAverage();
    info.started = tt::isoNow();
    info.status = "running";
    info.command = tt::commandLine(argc, argv);
    info.sessions_planned = 2 * repeats;
    std::string sets_text;
    for (const auto& s : sets) sets_text += " --set " + s;
    std::cout << "tele-window-bench: " << info.settings << ";" << sets_text << "\n"
              << "  " << info.sessions_planned << " sessions (headless and gui, alternating), "
              << "about " << clockText(info.sessions_planned * (duration_s + tt::kRunOverhead_s))
              << "; results in " << out << std::endl;

    const fs::path out_dir(out);
    fs::create_directories(out_dir / "runs");
    std::vector<Row> rows;
    auto writeOutputs = [&] {
      tt::writeText(out_dir / "results.csv", csvOf(rows));
      tt::writeText(out_dir / "summary.md", summaryOf(rows, info));
    };
    writeOutputs();

    const int64_t t_start = tele::nowNs();
    for (int r = 0; r < repeats; ++r) {
      // Alternating order (h,g then g,h ...), so that a drift of the machine cancels.
      const std::vector<std::string> order = r % 2 == 0
                                                 ? std::vector<std::string>{"headless", "gui"}
                                                 : std::vector<std::string>{"gui", "headless"};
      for (const auto& mode : order) {
        const Session s{mode, r, out_dir / "runs" / (mode + "_r" + std::to_string(r))};
        const Outcome o = runSession(b, s, stop);
        if (o.interrupted) {
          info.finished = tt::isoNow();
          info.status = "interrupted by signal " + std::to_string(o.signal);
          writeOutputs();
          throw tele::Error("interrupted by signal " + std::to_string(o.signal) + " after " +
                            std::to_string(rows.size()) + " of " +
                            std::to_string(info.sessions_planned) +
                            " sessions; partial results in " + out);
        }
        if (!o.failure.empty()) {
          info.finished = tt::isoNow();
          info.status = "failed: session " + s.name();
          writeOutputs();
          throw tele::Error("session " + s.name() + " failed: " + o.failure);
        }
        rows.push_back(readRow(b, s, o));
        writeOutputs();

        // Progress: this session's headline figures and the time left at the pace so far.
        const Row& row = rows.back();
        const size_t done = rows.size();
        const double elapsed_s = tele::nsToS(tele::nowNs() - t_start);
        const double eta_s = elapsed_s / static_cast<double>(done) *
                             static_cast<double>(info.sessions_planned - static_cast<int>(done));
        std::cout << "[" << done << "/" << info.sessions_planned << "] " << s.name() << ": ";
        if (mode == "gui") {
          std::cout << "window " << fixed(row.v.at("fps_median"), 1) << " fps (interval p99 "
                    << fixed(row.v.at("frame_interval_ms_p99"), 1) << " ms), ";
        }
        std::cout << "FT over the link p50 +" << fixed(row.v.at("ft_excess_ms_p50"), 3) << " p99 +"
                  << fixed(row.v.at("ft_excess_ms_p99"), 3) << " ms, lost "
                  << fixed(row.v.at("ft_samples_lost"), 0) << ", wake p99 "
                  << fixed(row.v.at("haptic_wake_us_p99"), 0) << " us vs bare "
                  << fixed(row.v.at("bare_wake_us_p99"), 0) << " ("
                  << fixed(row.v.at("wake_ratio"), 2) << "), master CPU "
                  << fixed(row.v.at("master_cpu_percent"), 0) << " %; run " << fixed(o.wall_s, 1)
                  << " s, ETA " << clockText(eta_s) << std::endl;
      }
    }
    info.finished = tt::isoNow();
    info.status = "complete";
    writeOutputs();
    std::cout << "\n"
              << summaryOf(rows, info) << "\nwrote " << (out_dir / "summary.md").string()
              << " and results.csv" << std::endl;
    return 0;
  });
}
