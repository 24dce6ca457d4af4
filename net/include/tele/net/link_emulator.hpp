// Link emulator: the wide-area link between master and slave, reproduced on one machine.
//
// LinkShaper decides, per direction, what happens to each datagram: loss (independent, or in
// bursts: a two-state Gilbert chain stepped per datagram, keyed by the average loss and the mean
// burst length), a FIFO
// bottleneck with a token-bucket bandwidth cap and a bounded queue (tail drop), then a fixed
// propagation delay plus Gaussian jitter (σ = jitter_ms, truncated at ±3σ; order is preserved
// unless reordering is asked for), reordering (a datagram held back reorder_ms so later ones
// overtake it) and duplication. It is pure arithmetic on timestamps and is unit-tested alone.
//
// LinkRelay is the `tele-link` process's engine: for each channel it listens on a master-facing
// port, learns the master's address from its tele datagrams (a new sender takes over only after
// the old one has been silent for 0.5 s), and relays everything through a slave-facing socket to
// the slave; replies travel back the same way. A single thread runs Asio with one timer for
// the earliest release; per-direction metrics report what was done.
#pragma once

#include <array>
#include <asio/io_context.hpp>
#include <cstdint>
#include <deque>
#include <memory>
#include <nlohmann/json.hpp>
#include <queue>
#include <random>
#include <string>
#include <vector>
#include "tele/net/timer.hpp"

#include "tele/core/histogram.hpp"
#include "tele/net/udp_channel.hpp"

namespace tele::net {

struct LinkDirectionParams {
  double delay_ms = 5.0;        // one-way propagation delay
  double jitter_ms = 0.0;       // σ of the Gaussian delay variation
  double loss = 0.0;            // probability a datagram is lost (0..1), on average
  double loss_burst = 1.0;      // 1: independent loss; more: bursts of this mean length
  double reorder = 0.0;         // probability a datagram is held back and overtaken (0..1)
  double reorder_ms = 2.0;      // how long a reordered datagram is held back
  double duplicate = 0.0;       // probability a datagram is delivered twice (0..1)
  double bandwidth_mbps = 0.0;  // bottleneck rate; 0 = unlimited
  double burst_kb = 64.0;       // token-bucket depth
  double queue_kb = 512.0;      // bottleneck queue; datagrams beyond are tail-dropped
};

struct LinkDirectionStats {
  uint64_t received = 0;
  uint64_t forwarded = 0;
  uint64_t dropped_loss = 0;
  uint64_t dropped_queue = 0;
  uint64_t duplicated = 0;
  uint64_t reordered = 0;
  uint64_t bytes_received = 0;
  uint64_t bytes_forwarded = 0;
};

class LinkShaper {
 public:
  LinkShaper(const LinkDirectionParams& params, uint64_t seed);

  // Fate of a datagram of `bytes` arriving at `arrival_ns`: fills `release_ns` with the times at
  // which copies leave the link and returns how many (0: dropped, 2: duplicated). A `priority`
  // datagram (the control channel: commands, FT samples, clock sync) passes the bottleneck ahead
  // of the queue, as a strict-priority (DiffServ EF) class would; its few bytes are not charged
  // to the cap. Order is kept within each class.
  int admit(int64_t arrival_ns, size_t bytes, std::array<int64_t, 2>& release_ns,
            bool priority = false);

  [[nodiscard]] const LinkDirectionStats& stats() const noexcept { return stats_; }
  [[nodiscard]] LinkDirectionStats& stats() noexcept { return stats_; }
  // Scheduled delay (release minus arrival) of every copy, ns.
  [[nodiscard]] const Histogram& scheduledDelayNs() const noexcept { return delay_ns_; }
  [[nodiscard]] const LinkDirectionParams& params() const noexcept { return p_; }
  // {"config": the parameters, the counts, "scheduled_delay_ms"}.
  [[nodiscard]] nlohmann::json json() const;

 private:
  int64_t bottleneckDeparture(int64_t arrival_ns, size_t bytes);
  bool lost();

  LinkDirectionParams p_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  std::normal_distribution<double> gauss_{0.0, 1.0};
  // The burst chain: P(good -> bad) and P(bad -> good) per datagram, and its state.
  double p_good_bad_ = 0.0;
  double p_bad_good_ = 1.0;
  bool bad_ = false;
  // Token bucket and bottleneck queue.
  double bytes_per_ns_ = 0.0;
  double burst_bytes_ = 0.0;
  double tokens_ = 0.0;
  int64_t tokens_at_ns_ = 0;
  int64_t free_at_ns_ = 0;
  std::deque<std::pair<int64_t, size_t>> queued_;  // (departure, bytes) still in the queue
  size_t queued_bytes_ = 0;
  std::array<int64_t, 2> last_fifo_release_ns_{};  // per class: [0] bulk, [1] priority
  LinkDirectionStats stats_;
  Histogram delay_ns_;
};

struct LinkChannelSpec {
  std::string name;               // "control", "video"
  uint16_t master_side_port = 0;  // where the master sends; 0 picks a free port
  PeerAddress slave;              // where the link forwards to
  bool priority = false;          // strict priority at the bottleneck (LinkShaper::admit)
};

struct LinkRelayConfig {
  std::string bind_host = "127.0.0.1";
  std::vector<LinkChannelSpec> channels;
  LinkDirectionParams to_slave;
  LinkDirectionParams to_master;
  uint64_t seed = 1;
};

class LinkRelay {
 public:
  // Binds every channel's sockets. Throws tele::NetworkError.
  explicit LinkRelay(const LinkRelayConfig& cfg);
  ~LinkRelay();

  // Runs the relay on the calling thread until stop().
  void run();
  // Thread-safe; run() returns soon after.
  void stop();
  [[nodiscard]] asio::io_context& io() noexcept { return io_; }
  // Master-facing port of channel i (useful when it was 0).
  [[nodiscard]] uint16_t masterSidePort(size_t i) const;
  // Metrics: per direction counts, scheduled delay and release lateness; what the delay line held
  // at its peak. Call after run().
  [[nodiscard]] nlohmann::json metrics() const;
  [[nodiscard]] const LinkShaper& shaper(bool to_slave) const noexcept {
    return to_slave ? to_slave_ : to_master_;
  }

 private:
  struct Channel {
    LinkChannelSpec spec;
    std::unique_ptr<UdpChannel> master_side;
    std::unique_ptr<UdpChannel> slave_side;
    PeerAddress master;  // learned from the master's datagrams
    int64_t master_heard_ns = 0;
    uint64_t master_changes = 0;
    uint64_t not_from_slave = 0;
    uint64_t to_master_no_peer = 0;
  };
  // A new master address replaces a silent one after this long.
  static constexpr int64_t kMasterTakeoverNs = 500'000'000;
  struct Pending {
    int64_t release_ns;
    uint64_t order;
    size_t channel;
    bool to_slave;
    size_t buffer;
    size_t size;
    bool operator>(const Pending& o) const {
      return release_ns != o.release_ns ? release_ns > o.release_ns : order > o.order;
    }
  };

  void learnMaster(Channel& ch, std::span<const uint8_t> d, const PeerAddress& from, int64_t t_ns);
  void onDatagram(size_t channel, bool to_slave, std::span<const uint8_t> d, int64_t t_ns);
  void arm();
  void releaseDue();
  size_t takeBuffer();

  LinkRelayConfig cfg_;
  asio::io_context io_;
  Timer timer_;
  std::vector<Channel> channels_;
  LinkShaper to_slave_;
  LinkShaper to_master_;
  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> pending_;
  std::vector<std::vector<uint8_t>> buffers_;
  std::vector<size_t> free_buffers_;
  uint64_t order_ = 0;
  size_t in_flight_bytes_ = 0;
  size_t peak_in_flight_ = 0;
  size_t peak_in_flight_bytes_ = 0;
  int64_t armed_for_ns_ = INT64_MAX;
  Histogram lateness_ns_[2];
  uint64_t send_failures_ = 0;
};

}  // namespace tele::net
