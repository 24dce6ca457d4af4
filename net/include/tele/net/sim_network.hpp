// An in-process network for lockstep sessions: the channels opened on it exchange datagrams
// through the link emulator's model (LinkShaper: loss, the bandwidth bottleneck and its queue,
// delay, jitter, reordering, duplication), one shaper per direction, on the engine's clock
// (nowNs(), a VirtualClock in a lockstep session). A datagram sent is queued with its release
// time; nothing arrives until deliverDue() is called, which the lockstep driver does when time
// reaches nextReleaseNs(). The queue is a real queue: what the shaper admits is held, in release
// order, until then.
//
//   net::SimNetwork net(p.link.to_slave, p.link.to_master, p.net.slave_control_port, p.link.seed);
//   slave.setTransport(net);  master.setTransport(net);
//   ... clock.set(net.nextReleaseNs()); net.deliverDue(clock.now()); ...
//
// Threads: one (the lockstep driver's). sendTo() takes a slot from a fixed pool (a full pool
// drops the datagram and counts it); it allocates only inside the shaper's bottleneck queue, when
// a bandwidth cap is set. The channels carry plain datagrams: secure() throws ConfigError (run
// lockstep sessions with security.insecure).
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <queue>
#include <vector>

#include "tele/net/datagram_channel.hpp"
#include "tele/net/link_emulator.hpp"
#include "tele/net/wire.hpp"

namespace tele::net {

class SimNetwork final : public Transport {
 public:
  static constexpr size_t kDefaultSlots = 4096;

  // Datagrams to `slave_port` take the to_slave direction, all others the to_master one.
  // `control_priority`: they pass the bottleneck as the control class (LinkShaper::admit).
  SimNetwork(const LinkDirectionParams& to_slave, const LinkDirectionParams& to_master,
             uint16_t slave_port, uint64_t seed, bool control_priority = true,
             size_t slots = kDefaultSlots);
  ~SimNetwork() override;
  SimNetwork(const SimNetwork&) = delete;
  SimNetwork& operator=(const SimNetwork&) = delete;

  // A channel at host:port (0: the next free port from 40000); `io` is not used (the handlers run
  // in deliverDue()). Throws NetworkError when the port is taken.
  std::unique_ptr<DatagramChannel> open(asio::io_context& io, const std::string& host,
                                        uint16_t port, const std::string& what) override;

  // When the next queued datagram is due; INT64_MAX when none is queued.
  [[nodiscard]] int64_t nextReleaseNs() const noexcept;
  // Hands every datagram due at `now_ns` or before to its receiver, in release order, stamped
  // with its release time. Returns how many were delivered.
  size_t deliverDue(int64_t now_ns);

  // Per direction: the shaper's counts and scheduled delay; undeliverable (no receiver on the
  // port) and pool-full drops; the queue's peak.
  [[nodiscard]] nlohmann::json metrics() const;

 private:
  class Channel;
  struct Pending {
    int64_t release_ns;
    uint64_t order;
    uint32_t slot;
    bool operator>(const Pending& o) const {
      return release_ns != o.release_ns ? release_ns > o.release_ns : order > o.order;
    }
  };
  struct Slot {
    std::array<uint8_t, kMaxLinkDatagram> bytes;
    size_t size = 0;
    PeerAddress from;
    uint16_t to_port = 0;
  };

  bool send(const Channel& from, std::span<const uint8_t> d, const PeerAddress& to) noexcept;
  void remove(const Channel* ch) noexcept;
  [[nodiscard]] Channel* find(uint16_t port) const noexcept;

  uint16_t slave_port_;
  bool control_priority_;
  LinkShaper to_slave_;
  LinkShaper to_master_;
  std::vector<Channel*> channels_;
  std::vector<Slot> slots_;
  std::vector<uint32_t> free_;
  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> pending_;
  uint64_t order_ = 0;
  uint16_t next_port_ = 40000;
  uint64_t pool_full_ = 0;
  uint64_t undeliverable_ = 0;
  size_t peak_queued_ = 0;
};

}  // namespace tele::net
