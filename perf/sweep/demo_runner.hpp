// Whole tele-demo sessions run from a perf tool (tele-sweep, tele-sync-experiment): finding
// tele-demo, running one session as a child process with its output in a log, a deadline and
// the stop signals passed on, and checking the metrics files it leaves; plus the small text
// helpers that the tools' progress lines and output files share.
//
//   const std::filesystem::path demo = tele::sweep::findDemo();
//   tele::sweep::DemoSession s{"default", {"sync.mode=off"}, 40.0, "out/x/runs/off_r0", true};
//   const tele::sweep::DemoResult r = tele::sweep::runDemoSession(demo, s, stop);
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

#include "tele/threads/signals.hpp"

namespace tele::sweep {

// What one tele-demo session costs beyond --duration: starting three processes, waiting for
// each to be ready, stopping them and writing the metrics (1.0-1.1 s measured on the 2-CPU VM).
constexpr double kRunOverhead_s = 1.2;
// A run that takes this much longer than --duration is hung; tele-demo's own start-up and
// stop timeouts add up to less.
constexpr double kRunTimeout_s = 120.0;

// A duration as "1:02:03" or "2:03".
std::string clockText(double s);
// `v` with `decimals` decimals, or "n/a" when not finite.
std::string fixed(double v, int decimals);
// The local time as 2026-12-13T10:11:12+0100.
std::string isoNow();
// This machine's host name, or "" when unknown.
std::string hostName();
// The three load averages of /proc/loadavg ("1.81 1.69 1.76").
std::string loadAverage();
// How many CPUs this process may run on (0 when unknown).
int allowedCpus();
// The command line as typed, each argument with a space or quote in it single-quoted.
std::string commandLine(int argc, char** argv);

// The last non-empty line of a log, for a one-line failure message.
std::string lastLine(const std::filesystem::path& path);
// Writes through a temporary file, so a reader never sees half a table. Throws tele::Error.
void writeText(const std::filesystem::path& path, const std::string& text);

// tele-demo beside the running binary (an install), else in the build tree's apps/. Throws
// tele::Error when there is none.
std::filesystem::path findDemo();

struct RunExit {
  int code = 0;  // exit code; 128 + N when killed by signal N
  bool timed_out = false;
};

// Runs `argv` with stdout and stderr into `log` and waits for it. A stop signal to the caller
// (held by `stop`) is passed on as SIGTERM, so a session ends cleanly with its metrics; so is a
// run still going after `timeout_s`. Throws tele::Error when it cannot start.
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
  double wall_s = 0.0;        // how long the session took
  std::filesystem::path log;  // DIR/demo.log: tele-demo's own output
};

// Runs one session and checks it: exit code 0 within --duration + kRunTimeout_s, master.json,
// slave.json (and link.json when expected) written, master.json readable. Throws tele::Error
// only when tele-demo cannot be started; every other failure is in the result.
DemoResult runDemoSession(const std::filesystem::path& demo, const DemoSession& session,
                          StopSignals& stop);

}  // namespace tele::sweep
