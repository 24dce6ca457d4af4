#include <doctest/doctest.h>

#include <array>
#include <asio/steady_timer.hpp>
#include <cmath>
#include <thread>
#include <utility>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/net/link_emulator.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;

namespace {

struct Stats {
  double mean = 0;
  double sd = 0;
  int n = 0;
};

// Feeds `count` datagrams `gap_ns` apart through a shaper, returning the release delays (ms).
std::vector<double> delays(LinkShaper& s, int count, int64_t gap_ns, size_t bytes = 100) {
  std::vector<double> d;
  std::array<int64_t, 2> rel{};
  for (int i = 0; i < count; ++i) {
    const int64_t t = sToNs(10.0) + i * gap_ns;
    const int n = s.admit(t, bytes, rel);
    for (int k = 0; k < n; ++k) d.push_back(nsToMs(rel[static_cast<size_t>(k)] - t));
  }
  return d;
}

Stats stats(const std::vector<double>& v) {
  Stats s;
  s.n = static_cast<int>(v.size());
  for (double x : v) s.mean += x;
  s.mean /= s.n;
  for (double x : v) s.sd += (x - s.mean) * (x - s.mean);
  s.sd = std::sqrt(s.sd / (s.n - 1));
  return s;
}

}  // namespace

TEST_CASE("fixed delay without jitter is exact") {
  LinkDirectionParams p;
  p.delay_ms = 5.0;
  LinkShaper s(p, 1);
  for (double d : delays(s, 1000, msToNs(1))) CHECK(d == doctest::Approx(5.0));
  CHECK(s.stats().received == 1000);
  CHECK(s.stats().dropped_loss == 0);
}

TEST_CASE("jitter has the configured standard deviation around the delay") {
  LinkDirectionParams p;
  p.delay_ms = 20.0;
  p.jitter_ms = 2.0;
  LinkShaper s(p, 3);
  // Datagrams far apart, so keeping the order never clips the distribution.
  const Stats st = stats(delays(s, 20000, msToNs(50)));
  CHECK(st.mean == doctest::Approx(20.0).epsilon(0.01));
  CHECK(st.sd == doctest::Approx(2.0 * 0.986).epsilon(0.04));  // truncated at 3 sigma
}

TEST_CASE("jitter keeps the order of closely spaced datagrams") {
  LinkDirectionParams p;
  p.delay_ms = 5.0;
  p.jitter_ms = 1.0;
  LinkShaper s(p, 5);
  std::array<int64_t, 2> rel{};
  int64_t last = 0;
  for (int i = 0; i < 5000; ++i) {
    REQUIRE(s.admit(i * 100'000, 64, rel) == 1);
    CHECK(rel[0] >= last);
    last = rel[0];
  }
}

TEST_CASE("loss follows the configured probability") {
  LinkDirectionParams p;
  p.loss = 0.3;
  LinkShaper s(p, 11);
  const int n = 50000;
  delays(s, n, msToNs(1));
  const double rate = static_cast<double>(s.stats().dropped_loss) / n;
  // Binomial sd is sqrt(0.21/n) = 0.002; allow 5 sd.
  CHECK(rate == doctest::Approx(0.3).epsilon(0.035));
}

// Runs of lost datagrams among `count` sent through a shaper: the loss rate and the mean run.
std::pair<double, double> lossRuns(LinkShaper& s, int count) {
  std::array<int64_t, 2> rel{};
  int lost = 0, runs = 0;
  bool in_run = false;
  for (int i = 0; i < count; ++i) {
    const bool gone = s.admit(sToNs(1.0) + int64_t{i} * 100'000, 1200, rel) == 0;
    lost += gone ? 1 : 0;
    runs += gone && !in_run ? 1 : 0;
    in_run = gone;
  }
  return {static_cast<double>(lost) / count, runs > 0 ? static_cast<double>(lost) / runs : 0.0};
}

TEST_CASE("bursty loss keeps the average rate and has the configured mean run") {
  constexpr int kN = 1'000'000;
  LinkDirectionParams p;
  p.loss = 0.05;
  {
    // Independent: runs are as long as chance makes them, 1 / (1 - loss) on average.
    LinkShaper s(p, 5);
    const auto [rate, run] = lossRuns(s, kN);
    // Binomial sd of the rate: sqrt(0.05 * 0.95 / 1e6) = 0.0002.
    CHECK(std::abs(rate - 0.05) < 0.002);
    CHECK(std::abs(run - 1.0 / 0.95) < 0.01);
  }
  for (const double burst : {4.0, 20.0}) {
    CAPTURE(burst);
    p.loss_burst = burst;
    LinkShaper s(p, 6);
    const auto [rate, run] = lossRuns(s, kN);
    // About 1e6 * 0.05 / burst runs of geometric length: the rate's sd is about 0.0014 at 20.
    CHECK(std::abs(rate - 0.05) < 0.005);
    CHECK(std::abs(run - burst) < 0.05 * burst);
    CHECK(s.stats().dropped_loss == static_cast<uint64_t>(std::llround(rate * kN)));
  }
}

TEST_CASE("reordering holds datagrams back so later ones overtake them") {
  LinkDirectionParams p;
  p.delay_ms = 1.0;
  p.reorder = 0.1;
  p.reorder_ms = 3.0;
  LinkShaper s(p, 13);
  std::array<int64_t, 2> rel{};
  std::vector<int64_t> releases;
  for (int i = 0; i < 10000; ++i) {
    REQUIRE(s.admit(i * msToNs(1), 64, rel) == 1);
    releases.push_back(rel[0]);
  }
  int inversions = 0;
  for (size_t i = 0; i + 1 < releases.size(); ++i) inversions += releases[i] > releases[i + 1];
  CHECK(static_cast<double>(s.stats().reordered) / 10000 == doctest::Approx(0.1).epsilon(0.1));
  CHECK(inversions > 500);
}

TEST_CASE("duplication delivers a second copy") {
  LinkDirectionParams p;
  p.duplicate = 0.2;
  LinkShaper s(p, 17);
  const auto d = delays(s, 10000, msToNs(1));
  CHECK(static_cast<double>(d.size() - 10000) / 10000 == doctest::Approx(0.2).epsilon(0.1));
  CHECK(s.stats().duplicated == d.size() - 10000);
}

TEST_CASE("the bandwidth cap holds the long-run rate and queues bursts") {
  LinkDirectionParams p;
  p.delay_ms = 0.0;
  p.bandwidth_mbps = 8.0;  // 1 MB/s = 1 byte per us
  p.burst_kb = 64.0;
  p.queue_kb = 100000.0;
  LinkShaper s(p, 19);
  // 2000 datagrams of 1000 B arriving all at once: 2 MB, 64 KiB of which pass in the burst.
  std::array<int64_t, 2> rel{};
  int64_t last = 0;
  for (int i = 0; i < 2000; ++i) {
    REQUIRE(s.admit(0, 1000, rel) == 1);
    last = rel[0];
  }
  const double expected_s = (2000.0 * 1000 - 65536) / 1e6;
  CHECK(nsToS(last) == doctest::Approx(expected_s).epsilon(0.01));
}

TEST_CASE("a full bottleneck queue tail-drops") {
  LinkDirectionParams p;
  p.bandwidth_mbps = 1.0;
  p.burst_kb = 1.0;
  p.queue_kb = 10.0;
  LinkShaper s(p, 23);
  std::array<int64_t, 2> rel{};
  int passed = 0;
  for (int i = 0; i < 1000; ++i) passed += s.admit(0, 1000, rel);
  // One datagram fits in the 1 KiB bucket, 10 KiB more queue; the rest are dropped.
  CHECK(passed == 1 + 10);
  CHECK(s.stats().dropped_queue == static_cast<uint64_t>(1000 - passed));
}

TEST_CASE("the relay forwards both ways over loopback with the configured delay") {
  // A "slave" socket that echoes, a "master" socket that sends; the relay in between.
  asio::io_context io;
  UdpChannel slave(io, "127.0.0.1", 0, "test slave");
  UdpChannel master(io, "127.0.0.1", 0, "test master");
  LinkRelayConfig cfg;
  cfg.to_slave.delay_ms = 3.0;
  cfg.to_master.delay_ms = 7.0;
  cfg.channels.push_back({"control", 0, resolvePeer("127.0.0.1", slave.localPort(), "slave")});
  LinkRelay relay(cfg);
  std::thread relay_thread([&] { relay.run(); });
  const PeerAddress link_addr = resolvePeer("127.0.0.1", relay.masterSidePort(0), "link");

  std::vector<int64_t> sent(50), at_slave(50, 0), back(50, 0);
  int echoed = 0;
  int returned = 0;
  slave.startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t t) {
    at_slave[d[5]] = t;
    ++echoed;
    slave.sendTo(d, from);
  });
  master.startReceiving([&](std::span<const uint8_t> d, const PeerAddress&, int64_t t) {
    back[d[5]] = t;
    if (++returned == 50) io.stop();
  });
  std::thread sender([&] {
    for (uint8_t i = 0; i < 50; ++i) {
      sent[i] = nowNs();
      // The link learns the way back only from tele datagrams: magic and version first.
      const uint8_t b[6] = {'T', 'E', 'L', 'E', kProtocolVersion, i};
      master.sendTo(b, link_addr);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  // Bounded: io.run returns when all 50 came back or the guard timer fires (a bound on a hung
  // test only: a sanitizer build on a busy machine may take its time).
  asio::steady_timer guard(io, std::chrono::seconds(60));
  guard.async_wait([&](asio::error_code ec) {
    if (!ec) io.stop();
  });
  io.run();
  sender.join();
  relay.stop();
  relay_thread.join();

  // Never early (the delay statistics themselves are checked on LinkShaper, without sockets or
  // clocks; how late the relay releases is a benchmark figure, reported in link.json).
  REQUIRE(returned == 50);
  for (int i = 0; i < 50; ++i) {
    CHECK(nsToMs(at_slave[i] - sent[i]) >= 3.0);
    CHECK(nsToMs(back[i] - sent[i]) >= 10.0);
  }
  const auto m = relay.metrics();
  CHECK(m["channels"]["control"]["master_changes"] == 1);
  CHECK(m["to_slave"]["forwarded"] == 50);
  CHECK(m["to_master"]["forwarded"] == 50);
}

TEST_CASE("foreign senders cannot divert the way back to the master") {
  asio::io_context io;
  UdpChannel slave(io, "127.0.0.1", 0, "test slave");
  UdpChannel master(io, "127.0.0.1", 0, "test master");
  UdpChannel intruder(io, "127.0.0.1", 0, "intruder");
  LinkRelayConfig cfg;
  cfg.to_slave.delay_ms = 0.0;
  cfg.to_master.delay_ms = 0.0;
  cfg.channels.push_back({"control", 0, resolvePeer("127.0.0.1", slave.localPort(), "slave")});
  LinkRelay relay(cfg);
  std::thread relay_thread([&] { relay.run(); });
  const PeerAddress link_addr = resolvePeer("127.0.0.1", relay.masterSidePort(0), "link");

  int at_slave = 0;
  int at_master = 0;
  int at_intruder = 0;
  slave.startReceiving([&](std::span<const uint8_t> d, const PeerAddress& from, int64_t) {
    ++at_slave;
    slave.sendTo(d, from);  // every datagram answered
  });
  // Run until the master has every reply (or a guard that only bounds a hung test fires), rather
  // than for a fixed time a busy machine may not be done in.
  constexpr int kReplies = 61;
  master.startReceiving([&](std::span<const uint8_t>, const PeerAddress&, int64_t) {
    if (++at_master == kReplies) io.stop();
  });
  intruder.startReceiving(
      [&](std::span<const uint8_t>, const PeerAddress&, int64_t) { ++at_intruder; });
  // The master speaks first, then the intruder floods with foreign and forged-looking datagrams;
  // the master speaks just before each of the intruder's, so it is never silent long enough to
  // be taken over, however late the timer fires.
  const uint8_t hello[6] = {'T', 'E', 'L', 'E', kProtocolVersion, 0};
  master.sendTo(hello, link_addr);
  asio::steady_timer t1(io, std::chrono::milliseconds(50));
  t1.async_wait([&](asio::error_code) {
    const uint8_t junk[3] = {1, 2, 3};
    for (int i = 0; i < 20; ++i) {
      master.sendTo(hello, link_addr);
      intruder.sendTo(junk, link_addr);
      intruder.sendTo(hello, link_addr);  // tele-looking, but the master is not silent
    }
  });
  asio::steady_timer guard(io, std::chrono::seconds(60));
  guard.async_wait([&](asio::error_code ec) {
    if (!ec) io.stop();
  });
  io.run();
  // A moment more, for anything extra or misrouted still on its way.
  io.restart();
  io.run_for(std::chrono::milliseconds(100));
  relay.stop();
  relay_thread.join();
  CHECK(at_slave == kReplies);
  CHECK(at_master == kReplies);  // every reply, the intruder's included, went to the master
  CHECK(at_intruder == 0);
}

TEST_CASE("priority datagrams pass a bandwidth bottleneck ahead of queued bulk") {
  tele::net::LinkDirectionParams p;
  p.delay_ms = 5.0;
  p.bandwidth_mbps = 10.0;  // 1250 bytes per ms
  p.burst_kb = 2.0;
  p.queue_kb = 1024.0;
  tele::net::LinkShaper shaper(p, 1);
  std::array<int64_t, 2> r{};
  // A 100 kB video burst at t = 0 needs about 80 ms through the bottleneck.
  int64_t last_bulk = 0;
  for (int i = 0; i < 70; ++i) {
    REQUIRE(shaper.admit(0, 1400, r) == 1);
    last_bulk = r[0];
  }
  CHECK(last_bulk > tele::msToNs(70));
  // A control datagram right after it leaves with the propagation delay only.
  REQUIRE(shaper.admit(tele::msToNs(1), 100, r, true) == 1);
  CHECK(r[0] == tele::msToNs(6));
  // Without priority it waits behind the burst.
  REQUIRE(shaper.admit(tele::msToNs(1), 100, r, false) == 1);
  CHECK(r[0] > last_bulk);
  // Each class keeps its own order.
  REQUIRE(shaper.admit(tele::msToNs(2), 100, r, true) == 1);
  CHECK(r[0] == tele::msToNs(7));
}
