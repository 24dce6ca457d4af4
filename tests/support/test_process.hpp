// A tele executable run by a test as a child process, for tests that stop, kill and restart the
// processes of a session one by one (tele-demo runs them as a block): stdout and stderr go to a
// log file, the test waits for the ": ready" line, reads the process's resident memory and ends
// it with a signal.
//
//   tele::test::TestProcess slave("slave", {bin + "/tele-slave", "--status", "0.2"}, "slave.log");
//   REQUIRE(slave.waitReady(120.0));     // a bound on a hung start only
//   const long rss_kB = slave.rssKb();   // VmRSS from /proc/<pid>/status
//   CHECK(slave.stop(SIGTERM) == 0);     // its exit code; -N when signal N ended it
//
// Not thread-safe: one test thread owns each process. The destructor kills a process still
// running, so a failed REQUIRE leaves no process behind.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "tele/core/clock.hpp"

extern char** environ;

namespace tele::test {

class TestProcess {
 public:
  // Starts argv[0] with `argv`, stdin from /dev/null, stdout and stderr into `log_path`
  // (truncated). Throws std::runtime_error when it cannot start.
  TestProcess(std::string name, const std::vector<std::string>& argv, std::string log_path)
      : name_(std::move(name)), log_path_(std::move(log_path)) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, log_path_.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
    // The child starts with SIGINT/SIGTERM unblocked and default, whatever the test does.
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    sigset_t none;
    sigset_t stops;
    sigemptyset(&none);
    sigemptyset(&stops);
    sigaddset(&stops, SIGINT);
    sigaddset(&stops, SIGTERM);
    posix_spawnattr_setsigmask(&attr, &none);
    posix_spawnattr_setsigdefault(&attr, &stops);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
    const int rc = posix_spawn(&pid_, args[0], &fa, &attr, args.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&attr);
    if (rc != 0) throw std::runtime_error("cannot start " + argv[0] + ": " + std::strerror(rc));
  }
  ~TestProcess() {
    if (!reaped_) stop(SIGKILL, 5.0);
  }
  TestProcess(const TestProcess&) = delete;
  TestProcess& operator=(const TestProcess&) = delete;

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] const std::string& logPath() const noexcept { return log_path_; }
  [[nodiscard]] pid_t pid() const noexcept { return pid_; }

  // True while the process has not exited (reaps it once it has).
  bool running() {
    if (reaped_) return false;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) != pid_) return true;
    reap(status);
    return false;
  }
  // Exit code once it has exited: its own, or -N when signal N ended it.
  [[nodiscard]] int exitCode() const noexcept { return code_; }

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
    if (reaped_) return -1;
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    }
    return -1;
  }

  // Sends `sig` and waits up to `timeout_s` for the exit (then SIGKILL). Returns exitCode().
  int stop(int sig, double timeout_s) {
    if (!running()) return code_;
    ::kill(pid_, sig);
    const int64_t deadline = nowNs() + sToNs(timeout_s);
    while (nowNs() < deadline) {
      if (!running()) return code_;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    reap(status);
    timed_out_ = true;
    return code_;
  }
  // True when stop() had to kill it after its timeout.
  [[nodiscard]] bool timedOut() const noexcept { return timed_out_; }

 private:
  void reap(int status) {
    reaped_ = true;
    code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  }

  std::string name_;
  std::string log_path_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  bool timed_out_ = false;
  int code_ = 0;
};

}  // namespace tele::test
