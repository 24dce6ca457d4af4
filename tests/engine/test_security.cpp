// The secured link between the engines under attack: forged, modified and replayed datagrams
// injected from the path between them are all rejected, and none is acted on.
#include <doctest/doctest.h>

#include <asio/io_context.hpp>
#include <atomic>
#include <cstring>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/engine/master_engine.hpp"
#include "tele/engine/slave_engine.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/sim/sim_setup.hpp"
#include "test_keys.hpp"
#include "wait_for.hpp"

using namespace tele;
using tele::test::waitFor;

namespace {

// Deadlines that only bound a hung test: a sanitizer build on a busy 2-core machine runs the
// engines several times slower than an idle one.
constexpr double kWaitS = 60.0;

// A man in the middle: relays between the master and the slave (the master's link.master_port
// points here), keeps copies of what the master sent, and injects datagrams of its own from
// the very address the slave knows the master by.
class Tap {
 public:
  explicit Tap(uint16_t slave_port)
      : channel_(io_, "127.0.0.1", 0, "tap"),
        slave_(net::resolvePeer("127.0.0.1", slave_port, "slave")) {
    channel_.startReceiving(
        [this](std::span<const uint8_t> d, const net::PeerAddress& from, int64_t) {
          if (from == slave_) {
            std::lock_guard lock(mu_);
            if (master_.valid()) channel_.sendTo(d, master_);
            return;
          }
          std::lock_guard lock(mu_);
          master_ = from;
          if (drop_to_slave.load()) return;
          // Sealed data (not the handshake) is what an attacker would replay.
          if (d.size() > net::kSealOverhead && d[4] == 3 && recorded_.size() < 4096) {
            recorded_.emplace_back(d.begin(), d.end());
          }
          channel_.sendTo(d, slave_);
        });
    thread_ = std::thread([this] { io_.run(); });
  }
  ~Tap() {
    io_.stop();
    thread_.join();
  }
  [[nodiscard]] uint16_t port() const { return channel_.localPort(); }
  std::vector<std::vector<uint8_t>> recorded() {
    std::lock_guard lock(mu_);
    return recorded_;
  }
  bool inject(std::span<const uint8_t> d) { return channel_.sendTo(d, slave_); }
  // While set, what the master sends is lost; the slave's datagrams still reach it.
  std::atomic<bool> drop_to_slave{false};

 private:
  asio::io_context io_;
  net::UdpChannel channel_;
  net::PeerAddress slave_, master_;
  std::mutex mu_;
  std::vector<std::vector<uint8_t>> recorded_;
  std::thread thread_;
};

// The link through the tap, secured, without video; `extra` settings after these.
Profile tapProfile(const std::vector<std::string>& extra) {
  std::vector<std::string> sets = {
      "link.enabled=true",   "link.host=127.0.0.1",        "net.slave_control_port=0",
      "video.enabled=false", "realtime.lock_memory=false", "security.key_dir=" + test::keyDir()};
  sets.insert(sets.end(), extra.begin(), extra.end());
  return loadProfile("default", sets);
}

// Both engines in this process, secured, the tap between them.
struct TapSession {
  explicit TapSession(const std::vector<std::string>& extra = {})
      : p(tapProfile(extra)), slave_dev(p), slave(p, slave_dev.mirrored, slave_dev.fts, nullptr) {
    slave.start();
    tap = std::make_unique<Tap>(slave.controlPort());
    p.link.master_port = tap->port();
    master_dev = std::make_unique<SimMasterDevices>(p);
    master = std::make_unique<MasterEngine>(p, master_dev->op);
    master_dev->op.watch(&master->operatorView());
    master->start();
  }
  Profile p;
  SimSlaveDevices slave_dev;
  SlaveEngine slave;
  std::unique_ptr<Tap> tap;
  std::unique_ptr<SimMasterDevices> master_dev;
  std::unique_ptr<MasterEngine> master;
};

}  // namespace

TEST_CASE("of 120000 forged, modified and replayed datagrams none is acted on") {
  TapSession ts;
  SlaveEngine& slave = ts.slave;
  MasterEngine& master = *ts.master;
  Tap& tap = *ts.tap;

  // The session is up and commands flow through the tap.
  REQUIRE(waitFor([&] { return slave.status().commands_received > 500; }, kWaitS));
  const auto recorded = tap.recorded();
  REQUIRE(recorded.size() > 100);
  const uint64_t commands_before = slave.status().commands_received;
  auto rejected = [&] {
    const SlaveStatus st = slave.status();
    return st.auth_rejected + st.replay_rejected;
  };

  std::mt19937_64 rng(7);
  uint64_t injected = 0, replayed = 0, modified = 0, forged = 0;
  constexpr uint64_t kTotal = 120000;
  while (injected < kTotal) {
    // In bursts, so the slave's socket buffer never overflows (every datagram is counted).
    for (int i = 0; i < 300 && injected < kTotal; ++i) {
      std::vector<uint8_t> d = recorded[rng() % recorded.size()];
      switch (injected % 3) {
        case 0: ++replayed; break;
        case 1: {
          // One bit anywhere: header, session, counter, ciphertext or tag.
          const size_t bit = rng() % (d.size() * 8);
          d[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
          ++modified;
          break;
        }
        default: {
          // A datagram of the right shape for the live session with a fresh counter, but with
          // no key behind it.
          const uint64_t counter = rng();
          std::memcpy(d.data() + 16, &counter, 8);
          for (size_t k = net::kSecureHeaderSize; k < d.size(); ++k) {
            d[k] = static_cast<uint8_t>(rng());
          }
          ++forged;
          break;
        }
      }
      if (tap.inject(d)) ++injected;
    }
    // In bursts, so the slave's socket buffer never overflows (every datagram is counted): the
    // next once the slave has counted all but the last burst, however slowly a sanitizer build
    // on a busy machine drains it.
    REQUIRE(waitFor([&] { return rejected() + 300 >= injected; }, kWaitS));
  }
  // Every injected datagram is counted as rejected before the run ends.
  REQUIRE(waitFor([&] { return rejected() >= injected; }, kWaitS));
  master.stop();
  slave.stop();
  const auto sm = slave.metrics();
  const auto mm = master.metrics();
  MESSAGE("injected: replayed " << replayed << ", modified " << modified << ", forged " << forged
                                << "; slave auth_rejected " << sm["auth_rejected"]
                                << ", replay_rejected " << sm["replay_rejected"]);
  CHECK(injected == kTotal);
  CHECK(sm["auth_rejected"].get<uint64_t>() + sm["replay_rejected"].get<uint64_t>() == injected);
  // Replays are known as replays; nothing modified or forged passed as one.
  CHECK(sm["replay_rejected"].get<uint64_t>() >= replayed);
  CHECK(sm["auth_rejected"].get<uint64_t>() >= forged);
  // None acted on: the slave took no more commands than the master sent, and nothing rejected
  // ever reached the decoder.
  CHECK(sm["commands_received"].get<uint64_t>() <= mm["commands_sent"].get<uint64_t>());
  CHECK(sm["rejected"]["total"] == 0);
  CHECK(sm["security"]["control"]["sessions"] == 1);
  // The operator's session carried on throughout: commands kept arriving while the attack ran,
  // and FT samples reached the master.
  CHECK(sm["commands_received"].get<uint64_t>() > commands_before);
  CHECK(mm["ft_samples_received"].get<uint64_t>() > 0);
  CHECK(mm["auth_rejected"] == 0);
}

TEST_CASE("a one-way loss (master to slave only) holds the arm, and it resumes without a jump") {
  // The master hears the slave throughout, so it never sees its link go down: it learns of the
  // hold from the slave's safety state and re-anchors; the slave obeys only targets near the
  // held pose until then. A link timeout of 1 s (the default is 100 ms), so that a loop stalled
  // on a busy machine does not stop the arm before the loss does: one stop, one resume.
  TapSession ts({"safety.link_timeout_ms=1000"});
  SlaveEngine& slave = ts.slave;
  MasterEngine& master = *ts.master;
  Tap& tap = *ts.tap;
  // The scripted operator is moving the arm.
  REQUIRE(waitFor([&] { return slave.status().moving; }, kWaitS));
  tap.drop_to_slave = true;
  const bool held = waitFor([&] { return slave.status().watchdog_stops == 1; }, kWaitS);
  INFO("slave: stops " << slave.status().watchdog_stops << " link "
                       << enumName(slave.status().link_state) << " commands "
                       << slave.status().commands_received);
  REQUIRE(held);
  const uint64_t applied_before = slave.status().commands_received;
  // The operator keeps moving the stylus while the slave hears nothing, for half a second.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  CHECK(master.status().link_state == LinkState::kUp);  // the slave's datagrams still arrive
  tap.drop_to_slave = false;
  REQUIRE(waitFor([&] { return slave.status().watchdog_resumes == 1; }, kWaitS));
  // Commands flow and move the arm again.
  REQUIRE(waitFor([&] { return slave.status().commands_received > applied_before + 500; }, kWaitS));
  master.stop();
  slave.stop();
  const auto sm = slave.metrics();
  const auto mm = master.metrics();
  INFO("slave watchdog " << sm["watchdog"].dump() << "\nmaster watchdog " << mm["watchdog"].dump());
  CHECK(mm["watchdog"]["slave_resume_guards"].get<uint64_t>() >= 1);
  // The first command obeyed after the resume was within 5 mm of the held hand: no jump.
  CHECK(sm["watchdog"]["resume_offset_mm"]["count"] == 1);
  CHECK(sm["watchdog"]["resume_offset_mm"]["max"].get<double>() <= 5.0);
  CHECK(sm["commands_applied"].get<uint64_t>() > 0);
}
