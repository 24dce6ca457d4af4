// The in-process network of lockstep sessions (net/sim_network.hpp) and the clock it runs on:
// a virtual clock installed for the process, timers that follow it, datagrams held in a real
// queue for the link emulator's delay.
#include <doctest/doctest.h>

#include <asio/io_context.hpp>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/sim_network.hpp"
#include "tele/net/timer.hpp"

using tele::net::PeerAddress;

namespace {

constexpr int64_t kT0 = 5'000'000'000;

tele::net::LinkDirectionParams direction(double delay_ms, double loss = 0.0) {
  tele::net::LinkDirectionParams d;
  d.delay_ms = delay_ms;
  d.jitter_ms = 0.0;
  d.loss = loss;
  return d;
}

struct Received {
  std::vector<uint8_t> bytes;
  PeerAddress from;
  int64_t t_ns;
};

}  // namespace

TEST_CASE("a virtual clock is the process's time while installed, one at a time") {
  const int64_t real = tele::nowNs();
  {
    tele::VirtualClock clock(kT0);
    tele::ScopedVirtualClock use(clock);
    CHECK(tele::virtualTime());
    CHECK(tele::nowNs() == kT0);
    clock.set(kT0 + 1'000);
    CHECK(tele::nowNs() == kT0 + 1'000);
    clock.set(kT0);  // never backwards
    CHECK(tele::nowNs() == kT0 + 1'000);
    CHECK(tele::monotonicNs() >= real);  // the real clock is still there
    tele::VirtualClock other(0);
    CHECK_THROWS_AS(tele::ScopedVirtualClock{other}, std::logic_error);
  }
  CHECK_FALSE(tele::virtualTime());
  CHECK(tele::nowNs() >= real);
}

TEST_CASE("a timer on virtual time fires at the poll after its deadline, not before") {
  tele::VirtualClock clock(kT0);
  tele::ScopedVirtualClock use(clock);
  asio::io_context io;
  tele::net::Timer t(io);
  int fired = 0;
  t.expires_after(std::chrono::milliseconds(20));
  t.async_wait([&](asio::error_code ec) { fired += ec ? 0 : 1; });
  io.poll();
  CHECK(fired == 0);
  clock.set(kT0 + tele::msToNs(19.999));
  io.poll();
  CHECK(fired == 0);
  clock.set(kT0 + tele::msToNs(20.0));
  io.poll();
  CHECK(fired == 1);
}

TEST_CASE("the in-process network holds each datagram for the link's delay, then delivers it") {
  tele::VirtualClock clock(kT0);
  tele::ScopedVirtualClock use(clock);
  tele::net::SimNetwork net(direction(5.0), direction(7.0), 47010, 1);
  asio::io_context io;
  auto slave = net.open(io, "127.0.0.1", 47010, "slave");
  auto master = net.open(io, "127.0.0.1", 0, "master");
  CHECK(master->localPort() != 0);
  std::vector<Received> at_slave, at_master;
  slave->startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t t) {
    at_slave.push_back({{d.begin(), d.end()}, from, t});
    // Answered at once, from inside the delivery.
    const std::array<uint8_t, 1> pong{9};
    CHECK(slave->sendTo(pong, from));
  });
  master->startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t t) {
    at_master.push_back({{d.begin(), d.end()}, from, t});
  });

  CHECK(net.nextReleaseNs() == INT64_MAX);
  const std::array<uint8_t, 3> ping{1, 2, 3};
  REQUIRE(master->sendTo(ping, tele::net::resolvePeer("127.0.0.1", 47010, "slave")));
  CHECK(net.nextReleaseNs() == kT0 + tele::msToNs(5.0));
  CHECK(net.deliverDue(kT0 + tele::msToNs(4.999)) == 0);
  clock.set(net.nextReleaseNs());
  CHECK(net.deliverDue(tele::nowNs()) == 1);
  REQUIRE(at_slave.size() == 1);
  CHECK(at_slave[0].bytes == std::vector<uint8_t>{1, 2, 3});
  CHECK(at_slave[0].t_ns == kT0 + tele::msToNs(5.0));
  CHECK(at_slave[0].from.toEndpoint().port() == master->localPort());
  // The answer goes the other way, over the other direction's 7 ms.
  CHECK(net.nextReleaseNs() == kT0 + tele::msToNs(12.0));
  clock.set(net.nextReleaseNs());
  CHECK(net.deliverDue(tele::nowNs()) == 1);
  REQUIRE(at_master.size() == 1);
  CHECK(at_master[0].bytes == std::vector<uint8_t>{9});
  const nlohmann::json m = net.metrics();
  CHECK(m["to_slave"]["forwarded"] == 1);
  CHECK(m["to_master"]["forwarded"] == 1);
}

TEST_CASE("the in-process network loses, counts what nobody receives, refuses what it cannot do") {
  tele::VirtualClock clock(kT0);
  tele::ScopedVirtualClock use(clock);
  tele::net::SimNetwork net(direction(5.0, 1.0), direction(5.0), 47010, 1, true, 2);
  asio::io_context io;
  auto master = net.open(io, "127.0.0.1", 0, "master");
  const std::array<uint8_t, 1> d{1};
  // Lost on the way, as UDP would: sent all the same.
  CHECK(master->sendTo(d, tele::net::resolvePeer("127.0.0.1", 47010, "slave")));
  CHECK(net.nextReleaseNs() == INT64_MAX);
  CHECK(net.metrics()["to_slave"]["dropped_loss"] == 1);
  // To a port where nobody listens: queued, then counted.
  const PeerAddress nobody = tele::net::resolvePeer("127.0.0.1", 47999, "nobody");
  CHECK(master->sendTo(d, nobody));
  CHECK(master->sendTo(d, nobody));
  // The pool holds two: a third is dropped and counted.
  CHECK(master->sendTo(d, nobody));
  CHECK(net.metrics()["pool_full"] == 1);
  clock.set(kT0 + tele::msToNs(5.0));
  CHECK(net.deliverDue(tele::nowNs()) == 0);
  CHECK(net.metrics()["undeliverable"] == 2);
  CHECK_THROWS_AS(net.open(io, "127.0.0.1", master->localPort(), "again"), tele::NetworkError);
  const tele::net::IdentityKeys self = tele::net::generateIdentity();
  tele::net::SecureSession session(tele::net::SecureRole::kInitiator, self,
                                   tele::net::generateIdentity().public_key, 200.0);
  CHECK_THROWS_AS(master->secure(session, {}), tele::ConfigError);
}
