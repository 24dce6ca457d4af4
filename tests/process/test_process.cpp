// tele::Process and tele::runCommand on /bin/sh and the coreutils: every exit is one ExitStatus,
// arguments reach the child as they are, each output goes where it was sent, the environment
// changes apply, a process group of its own when asked, the stop signals unblocked in the child
// whatever the parent blocks, SIGKILL after the grace period, timeouts, and clear errors.
#include <doctest/doctest.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/process/process.hpp"

namespace fs = std::filesystem;
using tele::CommandResult;
using tele::ExitStatus;
using tele::Output;
using tele::Process;
using tele::runCommand;
using tele::SpawnOptions;

namespace {

// A bound on a hung child only; every command here ends in milliseconds.
constexpr double kTimeout_s = 60.0;

CommandResult sh(const std::string& script, const tele::EnvChanges& env = {}) {
  return runCommand({"/bin/sh", "-c", script}, kTimeout_s, env);
}

std::string readText(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Reads `p`'s piped output until a line `line` (true) or the end of its output (false).
bool waitForLine(Process& p, const std::string& line) {
  const int64_t deadline = tele::nowNs() + tele::sToNs(kTimeout_s);
  while (tele::nowNs() < deadline) {
    p.waitOutput(1.0);
    for (const auto& l : p.readLines()) {
      if (l == line) return true;
    }
    if (p.outputClosed()) return false;
  }
  return false;
}

fs::path scratch(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("tele_test_process_" + std::to_string(getpid()));
  fs::create_directories(dir);
  return dir / name;
}

}  // namespace

TEST_CASE("an exit code and a killing signal are one ExitStatus each, described for messages") {
  const CommandResult ok = sh("exit 0");
  CHECK(ok.status == ExitStatus::exited(0));
  CHECK(ok.status.ok());
  const CommandResult three = sh("exit 3");
  CHECK(three.status == ExitStatus::exited(3));
  CHECK_FALSE(three.status.ok());
  CHECK(three.status.describe() == "exited with code 3");
  const CommandResult killed = sh("kill -9 $$");
  CHECK(killed.status == ExitStatus::killed(SIGKILL));
  CHECK_FALSE(killed.status.ok());
  CHECK(killed.status.describe() == "was killed by signal 9 (SIGKILL)");
  CHECK_FALSE(killed.timed_out);
}

TEST_CASE("arguments reach the child as they are: no shell splits, expands or unquotes them") {
  const CommandResult r = runCommand(
      {"/bin/sh", "-c", "printf '%s|' \"$@\"", "sh", "a b", "$HOME", "'q'", "*"}, kTimeout_s);
  CHECK(r.status.ok());
  CHECK(r.output == "a b|$HOME|'q'|*|");
}

TEST_CASE("runCommand captures stdout and stderr together, in the order written") {
  const CommandResult r = sh("echo out; echo err >&2; echo out2");
  CHECK(r.status.ok());
  CHECK(r.output == "out\nerr\nout2\n");
}

TEST_CASE("stdin is /dev/null unless the parent's is asked for") {
  // cat would wait on a terminal or a pipe; on /dev/null it ends at once with nothing.
  const CommandResult r = runCommand({"cat"}, kTimeout_s);
  CHECK_FALSE(r.timed_out);
  CHECK(r.status.ok());
  CHECK(r.output.empty());
}

TEST_CASE("output to a file (emptied or appended to), to /dev/null, or stderr after stdout") {
  const fs::path log = scratch("out.log");
  {
    std::ofstream(log) << "old\n";
    SpawnOptions o;
    o.out = Output::file(log.string());
    o.err = Output::toStdout();
    Process p({"/bin/sh", "-c", "echo one; echo two >&2"}, o);
    CHECK(p.wait() == ExitStatus::exited(0));
    CHECK(readText(log) == "one\ntwo\n");
  }
  {
    SpawnOptions o;
    o.out = Output::discard();
    o.err = Output::file(log.string(), /*append=*/true);
    Process p({"/bin/sh", "-c", "echo dropped; echo three >&2"}, o);
    CHECK(p.wait() == ExitStatus::exited(0));
    CHECK(readText(log) == "one\ntwo\nthree\n");
  }
}

TEST_CASE("the environment is the parent's with the changes asked for") {
  REQUIRE(setenv("TELE_TEST_A", "old", 1) == 0);
  REQUIRE(setenv("TELE_TEST_B", "there", 1) == 0);
  const CommandResult same = sh("echo \"$TELE_TEST_A|${TELE_TEST_B-unset}\"");
  CHECK(same.output == "old|there\n");
  tele::EnvChanges env;
  env.set = {"TELE_TEST_A=new", "TELE_TEST_C=c=d"};
  env.unset = {"TELE_TEST_B"};
  const CommandResult changed = sh(
      "echo \"$TELE_TEST_A|${TELE_TEST_B-unset}|$TELE_TEST_C\"; env | grep -c ^TELE_TEST_A=", env);
  CHECK(changed.output == "new|unset|c=d\n1\n");
  unsetenv("TELE_TEST_A");
  unsetenv("TELE_TEST_B");
  env.set = {"NO_VALUE"};
  CHECK_THROWS_WITH_AS(sh("true", env), doctest::Contains("'NO_VALUE' is not NAME=value"),
                       tele::Error);
}

TEST_CASE("a process group of its own only when asked for") {
  SpawnOptions own;
  own.own_process_group = true;
  Process grouped({"sleep", "30"}, own);
  Process plain({"sleep", "30"});
  CHECK(getpgid(grouped.pid()) == grouped.pid());
  CHECK(getpgid(plain.pid()) == getpgrp());
  CHECK(grouped.stop(SIGTERM, kTimeout_s) == ExitStatus::killed(SIGTERM));
  CHECK(plain.stop(SIGTERM, kTimeout_s) == ExitStatus::killed(SIGTERM));
}

TEST_CASE("the child takes SIGTERM even when the parent blocks it (as StopSignals does)") {
  sigset_t term;
  sigset_t before;
  sigemptyset(&term);
  sigaddset(&term, SIGTERM);
  REQUIRE(pthread_sigmask(SIG_BLOCK, &term, &before) == 0);
  Process p({"sleep", "30"});
  const ExitStatus st = p.stop(SIGTERM, kTimeout_s);
  pthread_sigmask(SIG_SETMASK, &before, nullptr);
  CHECK(st == ExitStatus::killed(SIGTERM));
  CHECK_FALSE(p.killedAfterGrace());
}

TEST_CASE("stop() sends SIGKILL once the grace period has passed") {
  SpawnOptions o;
  o.out = Output::pipe();
  Process p({"/bin/sh", "-c", "trap '' TERM; echo ready; exec sleep 30"}, o);
  REQUIRE(waitForLine(p, "ready"));
  const int64_t t0 = tele::nowNs();
  const ExitStatus st = p.stop(SIGTERM, 0.3);
  CHECK(st == ExitStatus::killed(SIGKILL));
  CHECK(p.killedAfterGrace());
  CHECK(tele::nsToS(tele::nowNs() - t0) >= 0.3);
  // Once it has ended, stop() and wait() only say how.
  CHECK(p.stop(SIGTERM, 10.0) == ExitStatus::killed(SIGKILL));
  CHECK(p.wait() == ExitStatus::killed(SIGKILL));
}

TEST_CASE("wait with a timeout: nothing while it runs, its status once it has ended") {
  Process sleeper({"sleep", "30"});
  CHECK_FALSE(sleeper.wait(0.05));
  CHECK(sleeper.running());
  CHECK_FALSE(sleeper.status());
  sleeper.signal(SIGINT);
  const auto st = sleeper.wait(kTimeout_s);
  REQUIRE(st);
  CHECK(*st == ExitStatus::killed(SIGINT));
  CHECK_FALSE(sleeper.running());
  REQUIRE(sleeper.status());
  CHECK(*sleeper.status() == ExitStatus::killed(SIGINT));

  Process quick({"/bin/sh", "-c", "exit 4"});
  const auto quick_st = quick.wait(kTimeout_s);
  REQUIRE(quick_st);
  CHECK(*quick_st == ExitStatus::exited(4));
}

TEST_CASE("readLines returns complete lines, and a last one without its newline at the end") {
  SpawnOptions o;
  o.out = Output::pipe();
  Process p({"/bin/sh", "-c", "printf 'a\\nb'; sleep 0.2; printf 'c\\nd'"}, o);
  std::vector<std::string> lines;
  while (!p.outputClosed()) {
    p.waitOutput(kTimeout_s);
    for (auto& l : p.readLines()) lines.push_back(l);
  }
  CHECK(lines == std::vector<std::string>{"a", "bc", "d"});
  CHECK(p.wait() == ExitStatus::exited(0));
}

TEST_CASE("runCommand stops a command past its timeout and says so") {
  const CommandResult r = runCommand({"/bin/sh", "-c", "echo started; exec sleep 30"}, 0.3);
  CHECK(r.timed_out);
  CHECK(r.status == ExitStatus::killed(SIGTERM));
  CHECK(r.output == "started\n");
}

TEST_CASE("the destructor stops a child still running") {
  pid_t pid = 0;
  {
    Process p({"sleep", "30"});
    pid = p.pid();
    REQUIRE(kill(pid, 0) == 0);
  }
  // Reaped, so the pid names no process of ours any more.
  CHECK(kill(pid, 0) == -1);
  CHECK(errno == ESRCH);
}

TEST_CASE("what cannot start is a clear error naming the program") {
  CHECK_THROWS_WITH_AS(Process({}), "cannot start a process: no program given", tele::Error);
  CHECK_THROWS_WITH_AS(Process({"/nonexistent/tele-x"}),
                       "cannot start /nonexistent/tele-x: No such file or directory", tele::Error);
  SpawnOptions to_missing_dir;
  to_missing_dir.out = Output::file("/nonexistent/dir/x.log");
  CHECK_THROWS_WITH_AS(Process({"true"}, to_missing_dir),
                       "cannot open /nonexistent/dir/x.log for the output of true: No such file or "
                       "directory",
                       tele::Error);
  SpawnOptions err_pipe;
  err_pipe.err = Output::pipe();
  CHECK_THROWS_WITH_AS(Process({"true"}, err_pipe), doctest::Contains("stderr has no pipe"),
                       tele::Error);
  SpawnOptions out_to_out;
  out_to_out.out = Output::toStdout();
  CHECK_THROWS_AS(Process({"true"}, out_to_out), tele::Error);
  Process no_pipe({"true"});
  CHECK_THROWS_WITH_AS(no_pipe.readOutput(), doctest::Contains("needs its stdout to be"),
                       tele::Error);
  CHECK(no_pipe.wait() == ExitStatus::exited(0));
  CHECK(no_pipe.name() == "true");
}

TEST_CASE("a child's stdin can be a pipe the parent writes, and closes") {
  SpawnOptions o;
  o.out = Output::pipe();
  o.stdin_pipe = true;
  Process p({"cat"}, o);
  CHECK(p.writeInput("hello\n"));
  CHECK(p.writeInput("world\n"));
  p.closeInput();  // cat reads the end of its input and ends
  std::string out;
  while (!p.outputClosed()) {
    p.waitOutput(kTimeout_s);
    out += p.readOutput();
  }
  CHECK(out == "hello\nworld\n");
  CHECK(p.wait() == ExitStatus::exited(0));
}

TEST_CASE("writing to a child that closed its stdin is a false, not a SIGPIPE") {
  SpawnOptions o;
  o.stdin_pipe = true;
  Process p({"/bin/sh", "-c", "exec 0<&-; sleep 0.1"}, o);
  // The child closes its only copy; the write then finds no reader.
  CHECK(p.wait() == ExitStatus::exited(0));
  CHECK_FALSE(p.writeInput("e\n"));
  Process q({"true"});
  CHECK_THROWS_AS((void)q.writeInput("x"), tele::Error);
}
