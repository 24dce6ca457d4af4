#pragma once
// tele::test::freePort: a UDP port that is free, for a process or engine a test starts.

#include <doctest/doctest.h>

#include <asio/io_context.hpp>
#include <cstdint>
#include <exception>
#include <random>
#include <set>

#include "tele/net/udp_channel.hpp"

namespace tele::test {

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
