// Test helpers for tests that run the executables: a command's exit status and output (through
// tele::runCommand, no shell). free_port.hpp has a free UDP port.
//
//   const tele::CommandResult r = tele::test::run(kBin + "/tele-slave", "--duration 1 --insecure");
//   CHECK(r.status == tele::ExitStatus::exited(2));
//   CHECK(r.output.find("cannot bind") != std::string::npos);
#pragma once

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "free_port.hpp"
#include "tele/process/process.hpp"

namespace tele::test {

// A bound on a hung command only: the slowest a test runs (tele-demo for 75 s over a 1.5 s link,
// a sanitizer build's start and stop on a busy machine) ends well within it.
constexpr double kCommandTimeout_s = 300.0;

// The words of `s`, split at spaces, for arguments written as one string in a test
// ("--set link.loss=2 --duration 1"). No quoting: an argument with a space in it must be an
// element of its own.
inline std::vector<std::string> words(std::string_view s) {
  std::vector<std::string> out;
  for (size_t at = 0; at < s.size();) {
    const size_t end = std::min(s.find(' ', at), s.size());
    if (end > at) out.emplace_back(s.substr(at, end - at));
    at = end + 1;
  }
  return out;
}

// `a`, then `b`.
inline std::vector<std::string> concat(std::vector<std::string> a,
                                       const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Runs `argv` to its end, stdout and stderr captured together; a command still running after
// kCommandTimeout_s is stopped and fails the test.
inline CommandResult run(const std::vector<std::string>& argv, const EnvChanges& env = {}) {
  CommandResult r = runCommand(argv, kCommandTimeout_s, env);
  CHECK_MESSAGE(!r.timed_out, argv[0] << " did not end within " << kCommandTimeout_s
                                      << " s; it wrote:\n"
                                      << r.output);
  return r;
}

// run() of `program` with the words of `args`.
inline CommandResult run(const std::string& program, std::string_view args,
                         const EnvChanges& env = {}) {
  return run(concat({program}, words(args)), env);
}

}  // namespace tele::test
