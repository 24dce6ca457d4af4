// A child process for tele-demo: started with posix_spawn, stdout piped back to the parent line
// by line, stderr into a log file, stopped with SIGTERM.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace tele::app {

class ChildProcess {
 public:
  // Starts `argv[0]` with `argv`; stderr goes to `log_path` (appended). Throws tele::Error.
  ChildProcess(std::string name, const std::vector<std::string>& argv, const std::string& log_path);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // Reads what stdout has (non-blocking) and returns the complete lines.
  std::vector<std::string> readLines();
  // Waits up to `timeout_s` for stdout to become readable; true if it is.
  bool waitReadable(double timeout_s) const;
  // Non-blocking: true (and exit code in `code`) once the child has exited.
  bool exited(int& code);
  // SIGTERM, then wait up to `timeout_s` (then SIGKILL). Returns the exit code (-signal).
  int terminate(double timeout_s);

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] int stdoutFd() const noexcept { return out_fd_; }

 private:
  std::string name_;
  pid_t pid_ = -1;
  int out_fd_ = -1;
  std::string partial_;
  bool reaped_ = false;
  int code_ = 0;
};

}  // namespace tele::app
