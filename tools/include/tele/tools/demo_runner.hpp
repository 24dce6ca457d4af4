// Whole tele-demo sessions run from a tool or a benchmark (tele-sweep, tele-sync-experiment,
// tele-soak, tele-window-bench): finding tele-demo and the other tele executables, running one
// session as a child process with its output in a log, a deadline and the stop signals passed
// on, and checking the metrics files it leaves.
//
//   const std::filesystem::path demo = tele::tools::findDemo();
//   tele::tools::DemoSession s{"default", {"sync.mode=off"}, 40.0, "out/x/runs/off_r0", true};
//   const tele::tools::DemoResult r = tele::tools::runDemoSession(demo, s, stop);
//   if (r.interrupted) ...;  // SIGINT/SIGTERM: the session was stopped cleanly
//   if (!r.failure.empty()) throw tele::Error(r.failure + "; log: " + r.log.string());
//   use(r.master);           // the session's master.json
//
// Not real-time: spawns processes, polls, writes files.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tele/process/process.hpp"
#include "tele/threads/signals.hpp"

namespace tele::tools {

// What one tele-demo session costs beyond --duration: starting three processes, waiting for
// each to be ready, stopping them and writing the metrics (1.0-1.1 s measured on the 2-CPU VM).
constexpr double kRunOverhead_s = 1.2;
// A run that takes this much longer than --duration is hung; tele-demo's own start-up and
// stop timeouts add up to less.
constexpr double kRunTimeout_s = 120.0;

// The tele executable `name` beside the running binary (an install), else in the build tree's
// `build_dir`/ ("apps", "perf"). Throws tele::Error when there is none.
std::filesystem::path findProgram(const std::string& name, const std::string& build_dir);
// findProgram("tele-demo", "apps").
std::filesystem::path findDemo();

struct RunExit {
  ExitStatus status;
  bool timed_out = false;  // still running after its timeout, so stopped
};

// How long a run asked to stop (a stop signal, or its timeout) has to end before SIGKILL.
constexpr double kRunStopGrace_s = 20.0;

// Runs `argv` with stdin from /dev/null, stdout and stderr into `log`, and waits for it. A stop
// signal to the caller (held by `stop`) is passed on as SIGTERM, so a session ends cleanly with
// its metrics; so is a run still going after `timeout_s`; SIGKILL follows kRunStopGrace_s later.
// Throws tele::Error when it cannot start.
RunExit runLogged(const std::vector<std::string>& argv, const std::filesystem::path& log,
                  StopSignals& stop, double timeout_s);

// One tele-demo session: `demo --profile P [--set s]... --duration D --metrics-dir DIR`.
struct DemoSession {
  std::string profile;            // name or .toml path
  std::vector<std::string> sets;  // "section.key=value", in order (a later one wins)
  double duration_s = 0.0;
  std::filesystem::path dir;      // emptied and created; metrics and demo.log go here
  bool expect_link = true;        // link.enabled: the session must write link.json too
  std::vector<std::string> args;  // more tele-demo arguments (e.g. "--gui")
};

struct DemoResult {
  bool interrupted = false;   // a stop signal arrived while it ran
  std::string failure;        // why the session failed, one line; empty when it succeeded
  nlohmann::json master;      // DIR/master.json when it succeeded
  nlohmann::json slave;       // DIR/slave.json when it succeeded
  double wall_s = 0.0;        // how long the session took
  std::filesystem::path log;  // DIR/demo.log: tele-demo's own output
};

// Runs one session and checks it: exited with code 0 within --duration + kRunTimeout_s,
// master.json, slave.json (and link.json when expected) written, master.json and slave.json
// readable. Throws tele::Error only when tele-demo cannot be started; every other failure is in the
// result.
DemoResult runDemoSession(const std::filesystem::path& demo, const DemoSession& session,
                          StopSignals& stop);

}  // namespace tele::tools
