#include "tele/tools/demo_runner.hpp"

#include <signal.h>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/tools/report_text.hpp"

namespace fs = std::filesystem;

namespace tele::tools {

fs::path findProgram(const std::string& name, const std::string& build_dir) {
  const fs::path bin = fs::read_symlink("/proc/self/exe").parent_path();
  for (const fs::path& p : {bin / name, bin.parent_path() / build_dir / name}) {
    if (fs::exists(p)) return p;
  }
  throw Error("cannot find " + name + " beside " + bin.string() + " or in the build tree's " +
              build_dir + "/");
}

fs::path findDemo() {
  return findProgram("tele-demo", "apps");
}

RunExit runLogged(const std::vector<std::string>& argv, const fs::path& log, StopSignals& stop,
                  double timeout_s) {
  SpawnOptions options;
  options.out = Output::file(log.string());
  options.err = Output::toStdout();
  Process p(argv, options);

  // Wait for its end, looking for a stop signal every 20 ms; ask it to stop on one or past the
  // deadline (SIGKILL if it will not).
  RunExit e;
  const int64_t deadline = nowNs() + sToNs(timeout_s);
  while (p.running()) {
    const bool stopping = stop.wait(0.02);
    e.timed_out = !stopping && nowNs() > deadline;
    if (stopping || e.timed_out) break;
  }
  e.status = p.stop(SIGTERM, kRunStopGrace_s);
  return e;
}

DemoResult runDemoSession(const fs::path& demo, const DemoSession& session, StopSignals& stop) {
  DemoResult res;
  res.log = session.dir / "demo.log";
  fs::remove_all(session.dir);
  fs::create_directories(session.dir);
  std::vector<std::string> cmd = {demo.string(), "--profile", session.profile};
  for (const auto& s : session.sets) cmd.insert(cmd.end(), {"--set", s});
  cmd.insert(cmd.end(), {"--duration", std::to_string(session.duration_s), "--metrics-dir",
                         session.dir.string()});
  cmd.insert(cmd.end(), session.args.begin(), session.args.end());
  const int64_t t_run = nowNs();
  const RunExit e = runLogged(cmd, res.log, stop, session.duration_s + kRunTimeout_s);
  res.wall_s = nsToS(nowNs() - t_run);

  // A stop signal makes the caller end with what it has, whatever the session left.
  if (stop.stopped()) {
    res.interrupted = true;
    return res;
  }
  // Otherwise the session must have ended by itself, with every metrics file written.
  if (e.timed_out) {
    res.failure = "did not finish within " + fixed(session.duration_s + kRunTimeout_s, 0) + " s";
  } else if (!e.status.ok()) {
    res.failure = "tele-demo " + e.status.describe() + ": " + lastLine(res.log);
  }
  std::vector<std::string> expected = {"master.json", "slave.json"};
  if (session.expect_link) expected.emplace_back("link.json");
  for (const auto& f : expected) {
    if (res.failure.empty() && !fs::exists(session.dir / f))
      res.failure = "tele-demo wrote no " + f;
  }
  if (res.failure.empty()) {
    try {
      res.master = readJsonFile((session.dir / "master.json").string());
      res.slave = readJsonFile((session.dir / "slave.json").string());
    } catch (const Error& err) {
      res.failure = err.what();
    }
  }
  return res;
}

}  // namespace tele::tools
