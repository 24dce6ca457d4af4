#include "demo_runner.hpp"

#include <fcntl.h>
#include <sched.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <thread>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"

extern char** environ;

namespace fs = std::filesystem;

namespace tele::sweep {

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

std::string loadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

int allowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  return sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : 0;
}

std::string commandLine(int argc, char** argv) {
  std::string s;
  for (int i = 0; i < argc; ++i) {
    const std::string a = argv[i];
    if (i > 0) s += ' ';
    s += a.find_first_of(" \t\"'$\\") == std::string::npos ? a : "'" + a + "'";
  }
  return s;
}

std::string lastLine(const fs::path& path) {
  std::ifstream in(path);
  std::string last;
  for (std::string l; std::getline(in, l);) {
    if (l.find_first_not_of(" \t\r") != std::string::npos) last = l;
  }
  return last;
}

void writeText(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << text;
    if (!out.flush()) throw Error("cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

fs::path findDemo() {
  const fs::path bin = fs::read_symlink("/proc/self/exe").parent_path();
  for (const fs::path& p : {bin / "tele-demo", bin.parent_path() / "apps" / "tele-demo"}) {
    if (fs::exists(p)) return p;
  }
  throw Error("cannot find tele-demo beside " + bin.string() + " or in the build tree's apps/");
}

RunExit runLogged(const std::vector<std::string>& argv, const fs::path& log, StopSignals& stop,
                  double timeout_s) {
  std::vector<char*> cargv;
  for (const auto& a : argv) cargv.push_back(const_cast<char*>(a.c_str()));
  cargv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  // The child starts with the signals that the caller blocks (StopSignals) unblocked.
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
  if (rc != 0) throw Error("cannot start " + argv[0] + ": " + std::strerror(rc));

  // Poll for its end; ask it to stop on a signal or past the deadline, kill it if it will not.
  RunExit e;
  const int64_t deadline = nowNs() + sToNs(timeout_s);
  int64_t kill_at = 0;
  int status = 0;
  while (true) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) throw Error("waitpid: " + std::string(std::strerror(errno)));
    if (kill_at == 0) {
      const bool stopping = stop.wait(0.02);
      e.timed_out = !stopping && nowNs() > deadline;
      if (stopping || e.timed_out) {
        kill(pid, SIGTERM);
        kill_at = nowNs() + sToNs(20.0);
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      if (nowNs() > kill_at) kill(pid, SIGKILL);
    }
  }
  e.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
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
  } else if (e.code != 0) {
    res.failure = "tele-demo exited with code " + std::to_string(e.code) + ": " + lastLine(res.log);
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
    } catch (const Error& err) {
      res.failure = err.what();
    }
  }
  return res;
}

}  // namespace tele::sweep
