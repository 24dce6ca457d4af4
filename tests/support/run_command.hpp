// Test helpers for tests that run the executables: a shell command's exit code and output, and
// a UDP port that is free.
#pragma once

#include <doctest/doctest.h>
#include <sys/wait.h>

#include <array>
#include <asio/io_context.hpp>
#include <cstdint>
#include <cstdio>
#include <set>
#include <string>

#include "tele/net/udp_channel.hpp"

namespace tele::test {

struct RunResult {
  int code = -1;
  std::string output;  // stdout and stderr
};

// Runs `cmd` through the shell and waits for it.
inline RunResult run(const std::string& cmd) {
  RunResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  REQUIRE(p != nullptr);
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), p)) r.output += buf.data();
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// A UDP port that was free a moment ago (bind to 0, read, close), and not one this process
// was given before: two calls in a row may otherwise get the same port back.
inline uint16_t freePort() {
  static std::set<uint16_t> given;
  for (int attempt = 0; attempt < 1000; ++attempt) {
    asio::io_context io;
    net::UdpChannel ch(io, "127.0.0.1", 0, "probe");
    const uint16_t port = ch.localPort();
    ch.close();
    if (given.insert(port).second) return port;
  }
  FAIL("no fresh free UDP port in 1000 tries");
  return 0;
}

}  // namespace tele::test
