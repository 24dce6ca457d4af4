#include "tele/net/link_emulator.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "tele/core/clock.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/net/wire.hpp"

namespace tele::net {

LinkShaper::LinkShaper(const LinkDirectionParams& params, uint64_t seed) : p_(params), rng_(seed) {
  if (p_.loss_burst > 1.0) {
    // The Gilbert chain loses every datagram in its bad state and none in its good one. Bad runs
    // last 1/P(bad->good) datagrams on average, and the chain is bad a share
    // P(good->bad) / (P(good->bad) + P(bad->good)) of the time: the average loss.
    p_bad_good_ = 1.0 / p_.loss_burst;
    p_good_bad_ = std::min(1.0, p_.loss * p_bad_good_ / std::max(1e-12, 1.0 - p_.loss));
  }
  if (p_.bandwidth_mbps > 0.0) {
    bytes_per_ns_ = p_.bandwidth_mbps * 1e6 / 8.0 / 1e9;
    burst_bytes_ = p_.burst_kb * 1024.0;
    tokens_ = burst_bytes_;
  }
}

int64_t LinkShaper::bottleneckDeparture(int64_t arrival_ns, size_t bytes) {
  if (bytes_per_ns_ <= 0.0) return arrival_ns;
  // FIFO: a datagram starts through the bottleneck when the previous one has left.
  const int64_t start = std::max(arrival_ns, free_at_ns_);
  tokens_ =
      std::min(burst_bytes_, tokens_ + bytes_per_ns_ * static_cast<double>(start - tokens_at_ns_));
  int64_t depart = start;
  if (tokens_ >= static_cast<double>(bytes)) {
    tokens_ -= static_cast<double>(bytes);
  } else {
    // Wait until the bucket holds enough tokens for this datagram.
    depart +=
        static_cast<int64_t>(std::ceil((static_cast<double>(bytes) - tokens_) / bytes_per_ns_));
    tokens_ = 0.0;
  }
  tokens_at_ns_ = depart;
  free_at_ns_ = depart;
  return depart;
}

bool LinkShaper::lost() {
  if (p_.loss <= 0.0) return false;
  if (p_.loss >= 1.0) return true;
  if (p_.loss_burst <= 1.0) return uniform_(rng_) < p_.loss;
  bad_ = uniform_(rng_) < (bad_ ? 1.0 - p_bad_good_ : p_good_bad_);
  return bad_;
}

int LinkShaper::admit(int64_t arrival_ns, size_t bytes, std::array<int64_t, 2>& release_ns,
                      bool priority) {
  ++stats_.received;
  stats_.bytes_received += bytes;
  // Random loss, before the bottleneck.
  if (lost()) {
    ++stats_.dropped_loss;
    return 0;
  }
  // Bottleneck queue: forget datagrams that have left it, tail-drop when it is full.
  if (bytes_per_ns_ > 0.0 && !priority) {
    while (!queued_.empty() && queued_.front().first <= arrival_ns) {
      queued_bytes_ -= queued_.front().second;
      queued_.pop_front();
    }
    if (static_cast<double>(queued_bytes_ + bytes) > p_.queue_kb * 1024.0) {
      ++stats_.dropped_queue;
      return 0;
    }
  }
  const int64_t depart = priority ? arrival_ns : bottleneckDeparture(arrival_ns, bytes);
  if (depart > arrival_ns) {
    queued_.emplace_back(depart, bytes);
    queued_bytes_ += bytes;
  }
  // Propagation delay with truncated Gaussian jitter.
  double delay_ms = p_.delay_ms;
  if (p_.jitter_ms > 0.0) delay_ms += p_.jitter_ms * std::clamp(gauss_(rng_), -3.0, 3.0);
  int64_t release = depart + msToNs(std::max(delay_ms, 0.0));
  // Order is kept unless this datagram is picked to be overtaken.
  int64_t& last_release = last_fifo_release_ns_[priority ? 1 : 0];
  if (p_.reorder > 0.0 && uniform_(rng_) < p_.reorder) {
    release = std::max(release, last_release) + msToNs(p_.reorder_ms);
    ++stats_.reordered;
  } else {
    release = std::max(release, last_release);
    last_release = release;
  }
  release_ns[0] = release;
  int n = 1;
  if (p_.duplicate > 0.0 && uniform_(rng_) < p_.duplicate) {
    release_ns[1] = release + kNsPerUs;
    ++stats_.duplicated;
    n = 2;
  }
  for (int i = 0; i < n; ++i) delay_ns_.record(release_ns[static_cast<size_t>(i)] - arrival_ns);
  return n;
}

LinkRelay::LinkRelay(const LinkRelayConfig& cfg)
    : cfg_(cfg),
      timer_(io_),
      to_slave_(cfg.to_slave, cfg.seed),
      to_master_(cfg.to_master, cfg.seed + 1) {
  channels_.reserve(cfg_.channels.size());
  for (const auto& spec : cfg_.channels) {
    Channel ch;
    ch.spec = spec;
    ch.master_side = std::make_unique<UdpChannel>(io_, cfg_.bind_host, spec.master_side_port,
                                                  "link " + spec.name + " master side");
    ch.slave_side =
        std::make_unique<UdpChannel>(io_, cfg_.bind_host, 0, "link " + spec.name + " slave side");
    channels_.push_back(std::move(ch));
  }
  for (size_t i = 0; i < channels_.size(); ++i) {
    channels_[i].master_side->startReceiving(
        [this, i](std::span<const uint8_t> d, const PeerAddress& from, int64_t t) {
          learnMaster(channels_[i], d, from, t);
          onDatagram(i, true, d, t);
        });
    channels_[i].slave_side->startReceiving([this, i](std::span<const uint8_t> d,
                                                      const PeerAddress&,
                                                      int64_t t) { onDatagram(i, false, d, t); });
  }
  buffers_.reserve(4096);
}

LinkRelay::~LinkRelay() {
  stop();
}

uint16_t LinkRelay::masterSidePort(size_t i) const {
  return channels_.at(i).master_side->localPort();
}

void LinkRelay::learnMaster(Channel& ch, std::span<const uint8_t> d, const PeerAddress& from,
                            int64_t t_ns) {
  // Only tele datagrams teach the route back, and a new sender takes it over only once the
  // current master has gone quiet (it restarted): foreign traffic cannot divert the replies.
  // Plain (TELE, version 1) or secure (TELS, secure_session.hpp): the relay cannot tell
  // authentic from forged secure datagrams; the slave's session does.
  const bool tele = d.size() >= 5 && d[0] == 'T' && d[1] == 'E' && d[2] == 'L' &&
                    ((d[3] == 'E' && d[4] == kProtocolVersion) || d[3] == 'S');
  if (!tele) return;
  if (from == ch.master) {
    ch.master_heard_ns = t_ns;
  } else if (!ch.master.valid() || t_ns - ch.master_heard_ns > kMasterTakeoverNs) {
    ch.master = from;
    ch.master_heard_ns = t_ns;
    ++ch.master_changes;
  }
}

size_t LinkRelay::takeBuffer() {
  if (!free_buffers_.empty()) {
    const size_t b = free_buffers_.back();
    free_buffers_.pop_back();
    return b;
  }
  buffers_.emplace_back();
  return buffers_.size() - 1;
}

void LinkRelay::onDatagram(size_t channel, bool to_slave, std::span<const uint8_t> d,
                           int64_t t_ns) {
  LinkShaper& shaper = to_slave ? to_slave_ : to_master_;
  std::array<int64_t, 2> release{};
  const int n = shaper.admit(t_ns, d.size(), release, channels_[channel].spec.priority);
  for (int i = 0; i < n; ++i) {
    const size_t b = takeBuffer();
    buffers_[b].assign(d.begin(), d.end());
    pending_.push(
        Pending{release[static_cast<size_t>(i)], order_++, channel, to_slave, b, d.size()});
    in_flight_bytes_ += d.size();
  }
  peak_in_flight_ = std::max(peak_in_flight_, pending_.size());
  peak_in_flight_bytes_ = std::max(peak_in_flight_bytes_, in_flight_bytes_);
  arm();
}

void LinkRelay::arm() {
  if (pending_.empty()) return;
  const int64_t next = pending_.top().release_ns;
  if (next >= armed_for_ns_) return;
  armed_for_ns_ = next;
  timer_.expires_at(TeleClock::time_point(std::chrono::nanoseconds(next)));
  // Re-arming cancels the wait in flight; that cancelled handler must not touch the timer again
  // (it would cancel the new wait in turn and spin).
  timer_.async_wait([this](asio::error_code ec) {
    if (ec == asio::error::operation_aborted) return;
    armed_for_ns_ = INT64_MAX;
    releaseDue();
    arm();
  });
}

void LinkRelay::releaseDue() {
  const int64_t now = nowNs();
  while (!pending_.empty() && pending_.top().release_ns <= now) {
    const Pending p = pending_.top();
    pending_.pop();
    Channel& ch = channels_[p.channel];
    LinkShaper& shaper = p.to_slave ? to_slave_ : to_master_;
    const std::span<const uint8_t> data(buffers_[p.buffer].data(), p.size);
    const PeerAddress& to = p.to_slave ? ch.spec.slave : ch.master;
    UdpChannel& out = p.to_slave ? *ch.slave_side : *ch.master_side;
    if (!to.valid()) {
      ++ch.to_master_no_peer;
    } else if (out.sendTo(data, to)) {
      ++shaper.stats().forwarded;
      shaper.stats().bytes_forwarded += p.size;
      lateness_ns_[p.to_slave ? 0 : 1].record(nowNs() - p.release_ns);
    } else {
      ++send_failures_;
    }
    free_buffers_.push_back(p.buffer);
    in_flight_bytes_ -= p.size;
  }
}

void LinkRelay::run() {
  auto guard = asio::make_work_guard(io_);
  io_.run();
}

void LinkRelay::stop() {
  io_.stop();
}

nlohmann::json LinkShaper::json() const {
  return nlohmann::json{{"config",
                         {{"delay_ms", p_.delay_ms},
                          {"jitter_ms", p_.jitter_ms},
                          {"loss", p_.loss},
                          {"loss_burst", p_.loss_burst},
                          {"reorder", p_.reorder},
                          {"duplicate", p_.duplicate},
                          {"bandwidth_mbps", p_.bandwidth_mbps},
                          {"queue_kb", p_.queue_kb}}},
                        {"received", stats_.received},
                        {"forwarded", stats_.forwarded},
                        {"dropped_loss", stats_.dropped_loss},
                        {"dropped_queue", stats_.dropped_queue},
                        {"duplicated", stats_.duplicated},
                        {"reordered", stats_.reordered},
                        {"bytes_received", stats_.bytes_received},
                        {"bytes_forwarded", stats_.bytes_forwarded},
                        {"scheduled_delay_ms", histogramJson(delay_ns_.snapshot(), 1e6)}};
}

nlohmann::json LinkRelay::metrics() const {
  auto dir = [&](const LinkShaper& s, const Histogram& late) {
    nlohmann::json j = s.json();
    j["release_lateness_us"] = histogramJson(late.snapshot(), 1e3);
    return j;
  };
  nlohmann::json channels = nlohmann::json::object();
  for (const auto& ch : channels_) {
    channels[ch.spec.name] = {{"master_side_port", ch.master_side->localPort()},
                              {"master", ch.master.toString()},
                              {"slave", ch.spec.slave.toString()},
                              {"master_changes", ch.master_changes},
                              {"dropped_not_from_slave", ch.not_from_slave},
                              {"dropped_no_master", ch.to_master_no_peer}};
  }
  // What the delay line holds: datagrams between arrival and release, and the buffers kept for
  // them (a buffer is reused, never freed, so the pool is the peak).
  size_t pool_bytes = 0;
  for (const auto& b : buffers_) pool_bytes += b.capacity();
  const nlohmann::json in_flight = {{"peak_datagrams", peak_in_flight_},
                                    {"peak_bytes", peak_in_flight_bytes_},
                                    {"buffers", buffers_.size()},
                                    {"buffer_bytes", pool_bytes}};
  return nlohmann::json{{"to_slave", dir(to_slave_, lateness_ns_[0])},
                        {"in_flight", in_flight},
                        {"to_master", dir(to_master_, lateness_ns_[1])},
                        {"channels", channels},
                        {"send_failures", send_failures_}};
}

}  // namespace tele::net
