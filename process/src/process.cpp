#include "tele/process/process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ostream>
#include <string_view>
#include <thread>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"

extern char** environ;

namespace tele {

namespace {

// How often a wait with a deadline looks at the child again.
constexpr int64_t kPollPeriod_ns = 2 * kNsPerMs;
// Longer waits than this are taken as this long (about three years), so that no deadline
// overflows.
constexpr double kLongestWait_s = 1e8;

// A file descriptor closed when it goes out of scope.
class Fd {
 public:
  Fd() = default;
  explicit Fd(int fd) noexcept : fd_(fd) {}
  ~Fd() { reset(); }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  [[nodiscard]] int get() const noexcept { return fd_; }
  int release() noexcept { return std::exchange(fd_, -1); }
  void reset(int fd = -1) noexcept {
    if (fd_ >= 0) ::close(fd_);
    fd_ = fd;
  }

 private:
  int fd_ = -1;
};

// posix_spawn's attribute and file-action objects, destroyed when they go out of scope.
struct SpawnSetup {
  posix_spawn_file_actions_t actions{};
  posix_spawnattr_t attr{};
  SpawnSetup() {
    posix_spawn_file_actions_init(&actions);
    posix_spawnattr_init(&attr);
  }
  ~SpawnSetup() {
    posix_spawn_file_actions_destroy(&actions);
    posix_spawnattr_destroy(&attr);
  }
  SpawnSetup(const SpawnSetup&) = delete;
  SpawnSetup& operator=(const SpawnSetup&) = delete;
};

std::string_view envName(std::string_view entry) {
  return entry.substr(0, entry.find('='));
}

// The parent's environment with `env` applied, as "NAME=value" strings.
std::vector<std::string> childEnvironment(const EnvChanges& env, const std::string& program) {
  for (const auto& s : env.set) {
    if (s.find('=') == std::string::npos || s.front() == '=') {
      throw Error("cannot start " + program + ": environment setting '" + s +
                  "' is not NAME=value");
    }
  }
  auto replaced = [&](std::string_view name) {
    return std::find(env.unset.begin(), env.unset.end(), name) != env.unset.end() ||
           std::any_of(env.set.begin(), env.set.end(),
                       [&](const std::string& s) { return envName(s) == name; });
  };
  std::vector<std::string> out;
  for (char** e = environ; *e != nullptr; ++e) {
    if (!replaced(envName(*e))) out.emplace_back(*e);
  }
  out.insert(out.end(), env.set.begin(), env.set.end());
  return out;
}

// Opens the file an Output names, for the child to write, close-on-exec; the caller owns it.
int openOutputFile(const Output& o, const std::string& program) {
  const int flags =
      O_WRONLY | O_CREAT | O_CLOEXEC | (o.kind == Output::Kind::kAppendFile ? O_APPEND : O_TRUNC);
  const int fd = ::open(o.path.c_str(), flags, 0644);
  if (fd < 0) {
    throw Error("cannot open " + o.path + " for the output of " + program + ": " +
                std::strerror(errno));
  }
  return fd;
}

// Adds the file action that sends the child's descriptor `target` (stdout or stderr) where `o`
// says. A file is opened into `file`, a pipe into `pipe_read` and `pipe_write`; the caller keeps
// them open until the child has started.
void addOutputAction(posix_spawn_file_actions_t& actions, const Output& o, int target,
                     const std::string& program, Fd& file, Fd& pipe_read, Fd& pipe_write) {
  switch (o.kind) {
    case Output::Kind::kInherit: break;
    case Output::Kind::kDiscard:
      posix_spawn_file_actions_addopen(&actions, target, "/dev/null", O_WRONLY, 0);
      break;
    case Output::Kind::kFile:
    case Output::Kind::kAppendFile:
      file.reset(openOutputFile(o, program));
      posix_spawn_file_actions_adddup2(&actions, file.get(), target);
      break;
    case Output::Kind::kPipe: {
      int fds[2];
      if (::pipe2(fds, O_CLOEXEC) != 0) {
        throw Error("cannot start " + program + ": pipe: " + std::strerror(errno));
      }
      pipe_read.reset(fds[0]);
      pipe_write.reset(fds[1]);
      posix_spawn_file_actions_adddup2(&actions, pipe_write.get(), target);
      break;
    }
    case Output::Kind::kToStdout:
      posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, target);
      break;
  }
}

std::string signalName(int sig) {
  const char* abbrev = sigabbrev_np(sig);
  return abbrev != nullptr ? std::string("SIG") + abbrev : "unknown";
}

}  // namespace

ExitStatus ExitStatus::fromWaitStatus(int wstatus) noexcept {
  if (WIFSIGNALED(wstatus)) return killed(WTERMSIG(wstatus));
  return exited(WEXITSTATUS(wstatus));
}

std::string ExitStatus::describe() const {
  if (signal != 0) {
    return "was killed by signal " + std::to_string(signal) + " (" + signalName(signal) + ")";
  }
  return "exited with code " + std::to_string(code);
}

std::ostream& operator<<(std::ostream& out, const ExitStatus& status) {
  return out << status.describe();
}

Process::Process(std::vector<std::string> argv, const SpawnOptions& options) {
  if (argv.empty() || argv[0].empty()) throw Error("cannot start a process: no program given");
  const std::string& program = argv[0];
  name_ = program.substr(program.rfind('/') + 1);
  if (options.out.kind == Output::Kind::kToStdout) {
    throw Error("cannot start " + program + ": its stdout cannot go to its stdout");
  }
  if (options.err.kind == Output::Kind::kPipe) {
    throw Error("cannot start " + program +
                ": stderr has no pipe of its own; send it to stdout (Output::toStdout())");
  }

  // The descriptors the child gets are opened here, close-on-exec, and duplicated onto 0, 1 and
  // 2 in the child only; the parent closes its copies once the child has started.
  SpawnSetup setup;
  Fd in_read;
  Fd in_write;
  if (options.stdin_pipe) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) {
      throw Error("cannot start " + program + ": no pipe for its stdin: " + std::strerror(errno));
    }
    in_read.reset(fds[0]);
    in_write.reset(fds[1]);
    posix_spawn_file_actions_adddup2(&setup.actions, in_read.get(), STDIN_FILENO);
  } else if (options.null_stdin) {
    posix_spawn_file_actions_addopen(&setup.actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  }
  // Stdout first: stderr's Output::toStdout() copies what stdout has become (actions run in order).
  Fd pipe_read;
  Fd pipe_write;
  Fd out_file;
  Fd err_file;
  addOutputAction(setup.actions, options.out, STDOUT_FILENO, program, out_file, pipe_read,
                  pipe_write);
  addOutputAction(setup.actions, options.err, STDERR_FILENO, program, err_file, pipe_read,
                  pipe_write);

  // The stop signals unblocked and at their default actions in the child, whatever the parent
  // blocks (StopSignals) or handles; and, if asked, a process group of its own.
  sigset_t none;
  sigemptyset(&none);
  sigset_t defaults;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGINT);
  sigaddset(&defaults, SIGTERM);
  posix_spawnattr_setsigmask(&setup.attr, &none);
  posix_spawnattr_setsigdefault(&setup.attr, &defaults);
  short flags = POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF;
  if (options.own_process_group) {
    posix_spawnattr_setpgroup(&setup.attr, 0);
    flags |= POSIX_SPAWN_SETPGROUP;
  }
  posix_spawnattr_setflags(&setup.attr, flags);

  // The environment: the parent's own unless there are changes to it.
  std::vector<std::string> env_strings;
  std::vector<char*> envp;
  char** env = environ;
  if (!options.env.set.empty() || !options.env.unset.empty()) {
    env_strings = childEnvironment(options.env, program);
    for (auto& s : env_strings) envp.push_back(s.data());
    envp.push_back(nullptr);
    env = envp.data();
  }
  std::vector<char*> args;
  for (auto& a : argv) args.push_back(a.data());
  args.push_back(nullptr);
  const int rc =
      posix_spawnp(&pid_, program.c_str(), &setup.actions, &setup.attr, args.data(), env);
  if (rc != 0) throw Error("cannot start " + program + ": " + std::strerror(rc));

  // The parent reads the pipe without blocking; the child's ends close with the Fds.
  if (pipe_read.get() >= 0) {
    ::fcntl(pipe_read.get(), F_SETFL, ::fcntl(pipe_read.get(), F_GETFL) | O_NONBLOCK);
    out_fd_ = pipe_read.release();
  }
  in_fd_ = in_write.release();
}

Process::~Process() {
  // A destructor cannot report a child it could not wait for: that one is left to init.
  try {
    if (pid_ > 0 && !status_) stop(SIGTERM, kDestructorGrace_s);
  } catch (const Error&) {
  }
  if (out_fd_ >= 0) ::close(out_fd_);
  closeInput();
}

void Process::reap(int wstatus) {
  status_ = ExitStatus::fromWaitStatus(wstatus);
}

bool Process::running() {
  if (status_) return false;
  for (;;) {
    int wstatus = 0;
    const pid_t r = ::waitpid(pid_, &wstatus, WNOHANG);
    if (r == 0) return true;
    if (r == pid_) {
      reap(wstatus);
      return false;
    }
    if (errno != EINTR) {
      throw Error("cannot wait for " + name_ + " (pid " + std::to_string(pid_) +
                  "): " + std::strerror(errno));
    }
  }
}

std::optional<ExitStatus> Process::wait(double timeout_s) {
  const int64_t deadline = nowNs() + sToNs(std::clamp(timeout_s, 0.0, kLongestWait_s));
  // Polled: waitpid has no deadline of its own (a pidfd would, but some container sandboxes
  // refuse pidfd_open), and no caller needs its end to the millisecond.
  while (running()) {
    const int64_t left_ns = deadline - nowNs();
    if (left_ns <= 0) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::min(left_ns, kPollPeriod_ns)));
  }
  return status_;
}

ExitStatus Process::wait() {
  while (!status_) {
    int wstatus = 0;
    const pid_t r = ::waitpid(pid_, &wstatus, 0);
    if (r == pid_) {
      reap(wstatus);
    } else if (r < 0 && errno != EINTR) {
      throw Error("cannot wait for " + name_ + " (pid " + std::to_string(pid_) +
                  "): " + std::strerror(errno));
    }
  }
  return *status_;
}

void Process::signal(int sig) {
  if (!status_) ::kill(pid_, sig);
}

ExitStatus Process::stop(int sig, double grace_s) {
  if (!running()) return *status_;
  signal(sig);
  if (const auto st = wait(grace_s)) return *st;
  signal(SIGKILL);
  killed_after_grace_ = true;
  return wait();
}

void Process::checkPipe(const char* what) const {
  if (out_fd_ < 0) throw Error(name_ + ": " + what + " needs its stdout to be Output::pipe()");
}

bool Process::waitOutput(double timeout_s) const {
  checkPipe("waitOutput");
  if (output_closed_) return true;
  pollfd p{out_fd_, POLLIN, 0};
  // Rounded up, so that a short wait never becomes a busy loop of zero-millisecond polls.
  const int timeout_ms = static_cast<int>(std::ceil(std::clamp(timeout_s, 0.0, 3600.0) * 1e3));
  int r = 0;
  do {
    r = ::poll(&p, 1, timeout_ms);
  } while (r < 0 && errno == EINTR);
  return r > 0;
}

std::string Process::readOutput() {
  checkPipe("readOutput");
  std::string out;
  char buf[4096];
  while (!output_closed_) {
    const ssize_t n = ::read(out_fd_, buf, sizeof buf);
    if (n > 0) {
      out.append(buf, static_cast<size_t>(n));
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      break;  // nothing more for now
    } else {
      output_closed_ = true;  // the end of the output (or a pipe that cannot be read any more)
    }
  }
  return out;
}

std::vector<std::string> Process::readLines() {
  partial_line_ += readOutput();
  std::vector<std::string> lines;
  size_t pos = 0;
  for (size_t nl; (nl = partial_line_.find('\n', pos)) != std::string::npos; pos = nl + 1) {
    lines.push_back(partial_line_.substr(pos, nl - pos));
  }
  partial_line_.erase(0, pos);
  // At the end of the output, a last line without its '\n' is a line too.
  if (output_closed_ && !partial_line_.empty()) lines.push_back(std::exchange(partial_line_, {}));
  return lines;
}

CommandResult runCommand(const std::vector<std::string>& argv, double timeout_s,
                         const EnvChanges& env) {
  SpawnOptions options;
  options.out = Output::pipe();
  options.err = Output::toStdout();
  options.env = env;
  Process p(argv, options);
  CommandResult r;
  const int64_t deadline = nowNs() + sToNs(std::clamp(timeout_s, 0.0, kLongestWait_s));
  auto left_s = [&] { return std::max(0.0, nsToS(deadline - nowNs())); };
  // Read until the output ends (the command, and whatever it started, closed it) or the deadline.
  while (!p.outputClosed() && left_s() > 0.0) {
    p.waitOutput(left_s());
    r.output += p.readOutput();
  }
  // Then the command's end, by the same deadline; past it, the command is stopped.
  if (const auto st = p.wait(left_s())) {
    r.status = *st;
    return r;
  }
  r.timed_out = true;
  r.status = p.stop(SIGTERM, kCommandStopGrace_s);
  r.output += p.readOutput();
  return r;
}

bool Process::writeInput(std::string_view text) {
  if (in_fd_ < 0) throw Error(name_ + ": writeInput needs SpawnOptions::stdin_pipe");
  // SIGPIPE blocked on this thread while writing: a child that closed its stdin is a false here,
  // and the signal it raised is taken back before it is unblocked.
  sigset_t pipe_set;
  sigset_t old;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
  bool ok = true;
  while (!text.empty()) {
    const ssize_t n = ::write(in_fd_, text.data(), text.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      if (errno == EPIPE) {
        const timespec zero{};
        (void)sigtimedwait(&pipe_set, nullptr, &zero);
      }
      ok = false;
      break;
    }
    text.remove_prefix(static_cast<size_t>(n));
  }
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  return ok;
}

void Process::closeInput() noexcept {
  if (in_fd_ >= 0) ::close(in_fd_);
  in_fd_ = -1;
}

}  // namespace tele
