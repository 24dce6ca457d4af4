// A tele executable run by a test as a child process (a tele::Process), for tests that stop, kill
// and restart the processes of a session one by one (tele-demo runs them as a block): stdin from
// /dev/null, stdout and stderr into a log file that the test reads while it runs; the test waits
// for the ": ready" line, reads the process's resident memory and ends it with a signal.
//
//   tele::test::TestProcess slave("slave", {bin + "/tele-slave", "--status", "0.2"}, "slave.log");
//   REQUIRE(slave.waitReady(120.0));     // a bound on a hung start only
//   const long rss_kB = slave.rssKb();   // VmRSS from /proc/<pid>/status
//   CHECK(slave.stop(SIGTERM, 60.0) == tele::ExitStatus::exited(0));
//
// Not thread-safe: one test thread owns each process. The destructor stops a process still
// running (tele::Process's), so a failed REQUIRE leaves no process behind.
#pragma once

#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/process/process.hpp"

namespace tele::test {

class TestProcess {
 public:
  // Starts argv[0] with `argv`, its output into `log_path` (emptied). Throws tele::Error when it
  // cannot start.
  TestProcess(std::string name, const std::vector<std::string>& argv, std::string log_path)
      : name_(std::move(name)), log_path_(std::move(log_path)), process_(argv, logTo(log_path_)) {}

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] const std::string& logPath() const noexcept { return log_path_; }
  [[nodiscard]] pid_t pid() const noexcept { return process_.pid(); }

  // True while the process has not exited.
  bool running() { return process_.running(); }
  // How it ended, once it has.
  [[nodiscard]] const std::optional<ExitStatus>& status() const noexcept {
    return process_.status();
  }

  // Everything it has written so far, from byte `from` on.
  [[nodiscard]] std::string log(size_t from = 0) const {
    std::ifstream in(log_path_, std::ios::binary);
    in.seekg(static_cast<std::streamoff>(from));
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  }
  // How many bytes it has written so far: a mark for log(from).
  [[nodiscard]] size_t logSize() const {
    std::ifstream in(log_path_, std::ios::binary | std::ios::ate);
    return in ? static_cast<size_t>(in.tellg()) : 0;
  }

  // Waits for its ": ready" line; false when it exited first or `timeout_s` passed.
  bool waitReady(double timeout_s) {
    const int64_t deadline = nowNs() + sToNs(timeout_s);
    while (nowNs() < deadline) {
      if (log().find(": ready") != std::string::npos) return true;
      if (!running()) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }

  // Resident memory (VmRSS) in kB, or -1 once it has exited.
  [[nodiscard]] long rssKb() const {
    if (process_.status()) return -1;
    std::ifstream in("/proc/" + std::to_string(process_.pid()) + "/status");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    }
    return -1;
  }

  // Sends `sig` and waits up to `timeout_s` for the end (then SIGKILL). How it ended.
  ExitStatus stop(int sig, double timeout_s) { return process_.stop(sig, timeout_s); }
  // True when stop() had to kill it after its timeout.
  [[nodiscard]] bool timedOut() const noexcept { return process_.killedAfterGrace(); }

 private:
  static SpawnOptions logTo(const std::string& path) {
    SpawnOptions o;
    o.out = Output::file(path);
    o.err = Output::toStdout();
    return o;
  }

  std::string name_;
  std::string log_path_;
  Process process_;
};

}  // namespace tele::test
