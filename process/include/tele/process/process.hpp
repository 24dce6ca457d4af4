// Child processes, for every tele program that runs another: tele-demo starting tele-slave,
// tele-link and tele-master; the tools running tele-demo sessions and the bare loop; the
// benchmarks; the tests running the executables. A child is started with posix_spawn from an
// argument vector (no shell: nothing is quoted, split or expanded); its stdout and stderr are
// inherited, discarded, written to a file or read back through a pipe; its environment is the
// parent's with changes; it runs in the parent's process group or in one of its own. However it
// ends, the parent learns it as one ExitStatus.
//
//   tele::Process slave({bin + "/tele-slave", "--status", "1"},
//                       {.out = tele::Output::file("slave.log"), .err = tele::Output::toStdout()});
//   ...
//   const tele::ExitStatus st = slave.stop(SIGTERM, 10.0);  // SIGKILL if not gone within 10 s
//   if (!st.ok()) std::cerr << slave.name() << " " << st.describe() << "\n";
//
//   const tele::CommandResult r = tele::runCommand({bin + "/tele-keygen", dir}, 60.0);
//   if (!r.status.ok()) throw tele::Error("tele-keygen " + r.status.describe() + ": " + r.output);
//
// A child starts with no signal blocked and SIGINT and SIGTERM at their default actions,
// whatever the parent has (tele::StopSignals blocks both in the parent). Not real-time: spawns,
// polls and reads. One thread owns each Process; Processes owned by different threads may run at
// the same time.
#pragma once

#include <sys/types.h>

#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace tele {

// How a child ended: by exiting with a code, or killed by a signal.
struct ExitStatus {
  int code = 0;    // the exit code (0..255) when it exited; 0 when a signal ended it
  int signal = 0;  // the signal that ended it; 0 when it exited

  static ExitStatus exited(int code) noexcept { return {code, 0}; }
  static ExitStatus killed(int signal) noexcept { return {0, signal}; }
  // From waitpid's status word.
  static ExitStatus fromWaitStatus(int wstatus) noexcept;

  // Exited with code 0.
  [[nodiscard]] bool ok() const noexcept { return signal == 0 && code == 0; }
  // "exited with code 2", "was killed by signal 9 (SIGKILL)": to follow the program's name.
  [[nodiscard]] std::string describe() const;
  bool operator==(const ExitStatus&) const = default;
};
// describe(), for messages and test output.
std::ostream& operator<<(std::ostream& out, const ExitStatus& status);

// Where one of a child's output streams goes.
struct Output {
  enum class Kind { kInherit, kDiscard, kFile, kAppendFile, kPipe, kToStdout };
  Kind kind = Kind::kInherit;
  std::string path;  // kFile and kAppendFile

  // The parent's own stream.
  static Output inherit() { return {}; }
  // /dev/null.
  static Output discard() { return {Kind::kDiscard, {}}; }
  // The file at `path`, created (mode 0644) and emptied, or with `append` written after what it
  // holds. Opened by the parent, so that a missing directory is the parent's clear error.
  static Output file(std::string path, bool append = false) {
    return {append ? Kind::kAppendFile : Kind::kFile, std::move(path)};
  }
  // A pipe the parent reads with Process::readOutput() or readLines(). Stdout only.
  static Output pipe() { return {Kind::kPipe, {}}; }
  // Wherever stdout goes, as a shell's 2>&1. Stderr only.
  static Output toStdout() { return {Kind::kToStdout, {}}; }
};

// Changes to the parent's environment for a child.
struct EnvChanges {
  std::vector<std::string> set;    // "NAME=value": added, or replacing NAME's value
  std::vector<std::string> unset;  // "NAME": removed
};

struct SpawnOptions {
  Output out;               // stdout
  Output err;               // stderr
  bool null_stdin = true;   // stdin from /dev/null; false: the parent's stdin
  bool stdin_pipe = false;  // stdin a pipe the parent writes (Process::writeInput()); wins
  EnvChanges env;
  // A process group of its own (its pid), so that the terminal's Ctrl-C reaches only the parent,
  // which then stops its children in the order it chooses (tele-demo).
  bool own_process_group = false;
};

// One child, owned: the Process reaps it, holds the read end of its stdout pipe, and stops it if
// it still runs when the Process goes. Neither copied nor moved (hold it in a unique_ptr to pass
// it around).
class Process {
 public:
  // How long the destructor gives a child still running to end after SIGTERM before SIGKILL.
  static constexpr double kDestructorGrace_s = 2.0;

  // Starts `argv[0]` (a path, or a name looked up in PATH) with `argv`. Throws tele::Error, naming
  // the program, when it cannot: an empty argv, an output file that cannot be opened, a program
  // that cannot be run, a pipe asked for stderr.
  explicit Process(std::vector<std::string> argv, const SpawnOptions& options = {});
  // A child still running is stopped as by stop(SIGTERM, kDestructorGrace_s).
  ~Process();
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;

  [[nodiscard]] pid_t pid() const noexcept { return pid_; }
  // argv[0]'s file name ("tele-slave"), for messages.
  [[nodiscard]] const std::string& name() const noexcept { return name_; }

  // True while the child has not ended; reaps it once it has. Never blocks.
  bool running();
  // How it ended, once running() or a wait has seen it end; nullopt before.
  [[nodiscard]] const std::optional<ExitStatus>& status() const noexcept { return status_; }
  // Waits up to `timeout_s` for the end: how it ended, or nullopt while it still runs.
  std::optional<ExitStatus> wait(double timeout_s);
  // Waits for the end, however long it takes.
  ExitStatus wait();
  // Sends `sig` to the child; nothing once it has been reaped.
  void signal(int sig);
  // Sends `sig`, waits up to `grace_s` for the end, then sends SIGKILL and waits. How it ended
  // (at once when it had ended already).
  ExitStatus stop(int sig, double grace_s);
  // True when stop() had to send SIGKILL after the grace period.
  [[nodiscard]] bool killedAfterGrace() const noexcept { return killed_after_grace_; }

  // With Output::pipe() for stdout (otherwise these throw tele::Error). Use readOutput() or
  // readLines(), not both.
  // Waits up to `timeout_s` for something to read or for the end of the output; true if so.
  bool waitOutput(double timeout_s) const;
  // What the child has written since the last call, without blocking ("" when nothing).
  std::string readOutput();
  // The complete lines (without '\n') the child has written since the last call, without
  // blocking; a line not yet ended waits for its end (or, at the end of the output, is the last).
  std::vector<std::string> readLines();
  // True once the output has ended: the child, and any process it passed the pipe to, closed it.
  [[nodiscard]] bool outputClosed() const noexcept { return output_closed_; }

  // With stdin_pipe: writes `text` to the child's stdin, whole. False when the child closed it
  // (or ended), without a SIGPIPE for the caller; throws tele::Error without stdin_pipe.
  bool writeInput(std::string_view text);
  // With stdin_pipe: closes the child's stdin (it reads the end of its input). Idempotent.
  void closeInput() noexcept;

 private:
  void checkPipe(const char* what) const;
  void reap(int wstatus);

  std::string name_;
  pid_t pid_ = -1;
  int out_fd_ = -1;  // the read end of the stdout pipe, non-blocking
  int in_fd_ = -1;   // the write end of the stdin pipe
  bool output_closed_ = false;
  std::string partial_line_;
  std::optional<ExitStatus> status_;
  bool killed_after_grace_ = false;
};

// What runCommand saw.
struct CommandResult {
  ExitStatus status;
  std::string output;      // stdout and stderr together, in the order written
  bool timed_out = false;  // still running after its timeout, so stopped (SIGTERM, then SIGKILL)
};

// How long runCommand gives a command past its timeout to end after SIGTERM before SIGKILL.
inline constexpr double kCommandStopGrace_s = 5.0;

// Runs `argv` to its end with stdin from /dev/null, capturing its stdout and stderr together; a
// command still running after `timeout_s` is stopped (SIGTERM, SIGKILL kCommandStopGrace_s
// later) and reported as timed out. The output is read until it ends or the deadline passes (a
// process the command left running may hold it open). Throws tele::Error when it cannot start.
CommandResult runCommand(const std::vector<std::string>& argv, double timeout_s,
                         const EnvChanges& env = {});

}  // namespace tele
