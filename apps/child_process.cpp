#include "child_process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"

extern char** environ;

namespace tele::app {

ChildProcess::ChildProcess(std::string name, const std::vector<std::string>& argv,
                           const std::string& log_path)
    : name_(std::move(name)) {
  int pipefd[2];
  if (pipe2(pipefd, O_CLOEXEC) != 0) throw Error(name_ + ": pipe: " + std::strerror(errno));
  const int log_fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) throw Error("cannot open log file " + log_path + ": " + std::strerror(errno));

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&fa, log_fd, STDERR_FILENO);
  // The child starts with SIGINT/SIGTERM unblocked and default, whatever the parent does.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  sigset_t defaults;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGINT);
  sigaddset(&defaults, SIGTERM);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &defaults);
  // Own process group: a Ctrl-C in the terminal reaches only the parent, which then stops the
  // children in order.
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(&attr,
                           POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP);

  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const int rc = posix_spawn(&pid_, args[0], &fa, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  ::close(pipefd[1]);
  ::close(log_fd);
  if (rc != 0) {
    ::close(pipefd[0]);
    throw Error("cannot start " + argv[0] + ": " + std::strerror(rc));
  }
  out_fd_ = pipefd[0];
  fcntl(out_fd_, F_SETFL, fcntl(out_fd_, F_GETFL) | O_NONBLOCK);
}

ChildProcess::~ChildProcess() {
  if (!reaped_ && pid_ > 0) terminate(2.0);
  if (out_fd_ >= 0) ::close(out_fd_);
}

std::vector<std::string> ChildProcess::readLines() {
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(out_fd_, buf, sizeof buf);
    if (n <= 0) break;
    partial_.append(buf, static_cast<size_t>(n));
  }
  std::vector<std::string> lines;
  size_t pos = 0;
  for (size_t nl; (nl = partial_.find('\n', pos)) != std::string::npos; pos = nl + 1) {
    lines.push_back(partial_.substr(pos, nl - pos));
  }
  partial_.erase(0, pos);
  return lines;
}

bool ChildProcess::waitReadable(double timeout_s) const {
  pollfd p{out_fd_, POLLIN, 0};
  return ::poll(&p, 1, static_cast<int>(timeout_s * 1000)) > 0;
}

bool ChildProcess::exited(int& code) {
  if (!reaped_) {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) != pid_) return false;
    reaped_ = true;
    code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  }
  code = code_;
  return true;
}

int ChildProcess::terminate(double timeout_s) {
  int code = 0;
  if (exited(code)) return code;
  ::kill(pid_, SIGTERM);
  const int64_t deadline = nowNs() + static_cast<int64_t>(timeout_s * 1e9);
  while (nowNs() < deadline) {
    if (exited(code)) return code;
    ::usleep(10'000);
  }
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
  reaped_ = true;
  code_ = -SIGKILL;
  return code_;
}

}  // namespace tele::app
