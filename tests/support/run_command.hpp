// Test helpers for tests that run the executables: a command's exit status and output (through
// tele::runCommand, no shell), and a UDP port that is free.
//
//   const tele::CommandResult r = tele::test::run(kBin + "/tele-slave", "--duration 1 --insecure");
//   CHECK(r.status == tele::ExitStatus::exited(2));
//   CHECK(r.output.find("cannot bind") != std::string::npos);
#pragma once

#include <doctest/doctest.h>

#include <algorithm>
#include <asio/io_context.hpp>
#include <cstdint>
#include <random>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "tele/net/udp_channel.hpp"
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

// A UDP port for a process the test starts, free a moment ago and not one this process was given
// before. It is drawn below the kernel's ephemeral range (net.ipv4.ip_local_port_range, from
// 32768), where no socket bound to port 0 (every test's engines, in parallel) can be handed it:
// a session that restarts a side on the same port finds it still free. Tried by binding it.
inline uint16_t freePort() {
  static std::set<uint16_t> given;
  static std::mt19937 pick(std::random_device{}());
  std::uniform_int_distribution<int> port_in(20000, 32767);
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const auto port = static_cast<uint16_t>(port_in(pick));
    if (given.count(port) != 0) continue;
    try {
      asio::io_context io;
      net::UdpChannel ch(io, "127.0.0.1", port, "probe");
      ch.close();
    } catch (const std::exception&) {
      continue;  // taken
    }
    given.insert(port);
    return port;
  }
  FAIL("no fresh free UDP port in 1000 tries");
  return 0;
}

}  // namespace tele::test
