#include "tele/net/sim_network.hpp"

#include <algorithm>
#include <cstring>

#include "tele/core/error.hpp"

namespace tele::net {

class SimNetwork::Channel final : public DatagramChannel {
 public:
  Channel(SimNetwork& net, const PeerAddress& local, uint16_t port)
      : net_(&net), local_(local), port_(port) {}
  ~Channel() override { close(); }

  void secure(SecureSession&, const PeerAddress&) override {
    throw ConfigError(
        "the in-process network of a lockstep session carries plain datagrams: run it with "
        "security.insecure = true");
  }
  void startReceiving(Handler handler) override { handler_ = std::move(handler); }
  void close() override {
    if (net_) net_->remove(this);
    net_ = nullptr;
    handler_ = nullptr;
  }
  bool sendTo(std::span<const uint8_t> d, const PeerAddress& to) noexcept override {
    if (net_ && net_->send(*this, d, to)) return true;
    ++send_failures_;
    return false;
  }
  [[nodiscard]] uint16_t localPort() const override { return port_; }
  [[nodiscard]] uint64_t sendFailures() const noexcept override { return send_failures_; }

  [[nodiscard]] const PeerAddress& local() const noexcept { return local_; }
  [[nodiscard]] uint16_t port() const noexcept { return port_; }
  void receive(std::span<const uint8_t> d, const PeerAddress& from, int64_t t_ns) const {
    if (handler_) handler_(d, from, t_ns);
  }

 private:
  SimNetwork* net_;
  PeerAddress local_;
  uint16_t port_;
  Handler handler_;
  uint64_t send_failures_ = 0;
};

SimNetwork::SimNetwork(const LinkDirectionParams& to_slave, const LinkDirectionParams& to_master,
                       uint16_t slave_port, uint64_t seed, bool control_priority, size_t slots)
    : slave_port_(slave_port),
      control_priority_(control_priority),
      to_slave_(to_slave, seed),
      to_master_(to_master, seed + 1),
      slots_(slots) {
  free_.reserve(slots);
  for (size_t i = slots; i-- > 0;) free_.push_back(static_cast<uint32_t>(i));
  // Room for every slot twice (a duplicated datagram shares nothing): pushes never allocate.
  std::vector<Pending> heap;
  heap.reserve(2 * slots);
  pending_ = decltype(pending_)(std::greater<>(), std::move(heap));
  channels_.reserve(16);
}

SimNetwork::~SimNetwork() {
  // Channels that outlive the network stop sending into it.
  for (Channel* ch : std::vector<Channel*>(channels_)) ch->close();
}

std::unique_ptr<DatagramChannel> SimNetwork::open(asio::io_context&, const std::string& host,
                                                  uint16_t port, const std::string& what) {
  if (port == 0) {
    while (find(next_port_) != nullptr) ++next_port_;
    port = next_port_++;
  } else if (find(port) != nullptr) {
    throw NetworkError(what + ": port " + std::to_string(port) +
                       " is already taken on the in-process network");
  }
  auto ch = std::make_unique<Channel>(*this, resolvePeer(host, port, what), port);
  channels_.push_back(ch.get());
  return ch;
}

SimNetwork::Channel* SimNetwork::find(uint16_t port) const noexcept {
  for (Channel* ch : channels_) {
    if (ch->port() == port) return ch;
  }
  return nullptr;
}

void SimNetwork::remove(const Channel* ch) noexcept {
  channels_.erase(std::remove(channels_.begin(), channels_.end(), ch), channels_.end());
}

bool SimNetwork::send(const Channel& from, std::span<const uint8_t> d,
                      const PeerAddress& to) noexcept {
  if (d.size() > kMaxLinkDatagram || !to.valid()) return false;
  const uint16_t to_port = to.toEndpoint().port();
  LinkShaper& shaper = to_port == slave_port_ ? to_slave_ : to_master_;
  std::array<int64_t, 2> release{};
  const int copies = shaper.admit(nowNs(), d.size(), release, control_priority_);
  for (int i = 0; i < copies; ++i) {
    if (free_.empty()) {
      ++pool_full_;
      continue;
    }
    const uint32_t s = free_.back();
    free_.pop_back();
    Slot& slot = slots_[s];
    std::memcpy(slot.bytes.data(), d.data(), d.size());
    slot.size = d.size();
    slot.from = from.local();
    slot.to_port = to_port;
    pending_.push(Pending{release[static_cast<size_t>(i)], order_++, s});
  }
  peak_queued_ = std::max(peak_queued_, pending_.size());
  // A datagram the link lost was sent all the same, as UDP's would be.
  return true;
}

int64_t SimNetwork::nextReleaseNs() const noexcept {
  return pending_.empty() ? INT64_MAX : pending_.top().release_ns;
}

size_t SimNetwork::deliverDue(int64_t now_ns) {
  size_t delivered = 0;
  std::array<uint8_t, kMaxLinkDatagram> bytes;
  while (!pending_.empty() && pending_.top().release_ns <= now_ns) {
    const Pending p = pending_.top();
    pending_.pop();
    // Copied out and the slot freed first: the receiver may send at once (a pong).
    const Slot& slot = slots_[p.slot];
    const size_t n = slot.size;
    const PeerAddress from = slot.from;
    const uint16_t to_port = slot.to_port;
    std::memcpy(bytes.data(), slot.bytes.data(), n);
    free_.push_back(p.slot);
    const Channel* to = find(to_port);
    if (!to) {
      ++undeliverable_;
      continue;
    }
    LinkDirectionStats& st = (to_port == slave_port_ ? to_slave_ : to_master_).stats();
    ++st.forwarded;
    st.bytes_forwarded += n;
    to->receive({bytes.data(), n}, from, p.release_ns);
    ++delivered;
  }
  return delivered;
}

nlohmann::json SimNetwork::metrics() const {
  return {{"to_slave", to_slave_.json()},
          {"to_master", to_master_.json()},
          {"pool_full", pool_full_},
          {"undeliverable", undeliverable_},
          {"peak_queued", peak_queued_}};
}

}  // namespace tele::net
