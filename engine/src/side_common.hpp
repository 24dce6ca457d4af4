// Pieces both engines share: link-state tracking, the side clock and the JSON of reject counts.
#pragma once

#include <time.h>

#include <asio/io_context.hpp>
#include <atomic>
#include <cstdint>
#include <future>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/counter.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/net/wire.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/realtime.hpp"

namespace tele::detail {

// The clock of one side: this machine's monotonic clock plus a simulated offset (zero on real
// machines; the slave's can be set to check that clock sync corrects it). Real-time safe.
struct SideClock {
  int64_t offset_ns = 0;
  [[nodiscard]] int64_t now() const noexcept { return nowNs() + offset_ns; }
};

// Time of the newest valid datagram from the peer, written by the receive thread.
class LinkWatch {
 public:
  explicit LinkWatch(double timeout_ms) : timeout_ns_(msToNs(timeout_ms)) {}
  void heard(int64_t t_ns) noexcept { last_ns_.store(t_ns, std::memory_order_relaxed); }
  [[nodiscard]] int64_t lastNs() const noexcept { return last_ns_.load(std::memory_order_relaxed); }
  // Connecting before the first datagram, then up or down.
  [[nodiscard]] LinkState state(int64_t now_ns) const noexcept {
    const int64_t last = lastNs();
    if (last == 0) return LinkState::kConnecting;
    return now_ns - last <= timeout_ns_ ? LinkState::kUp : LinkState::kDown;
  }

 private:
  int64_t timeout_ns_;
  std::atomic<int64_t> last_ns_{0};
};

// Decodes a datagram that must come from `peer`: false, and counted, when it does not decode or
// comes from anyone else. The receive thread's; real-time safe.
inline bool decodeFromPeer(std::span<const uint8_t> d, const net::PeerAddress& from,
                           const net::PeerAddress& peer, net::RejectCounters& rejects,
                           std::atomic<uint64_t>& unexpected_peer, net::Message& m) noexcept {
  const net::DecodeError e = net::decode(d, m);
  if (e != net::DecodeError::kOk) {
    rejects.count(e);
    return false;
  }
  if (!(from == peer)) {
    bump(unexpected_peer);
    return false;
  }
  return true;
}

// Per-reason counts of rejected datagrams plus the receivers' own reasons.
inline nlohmann::json rejectsJson(const net::RejectCounters& r, uint64_t wrong_direction,
                                  uint64_t unexpected_peer, uint64_t out_of_order) {
  nlohmann::json j = nlohmann::json::object();
  uint64_t total = 0;
  for (size_t i = 1; i < net::kDecodeErrorCount; ++i) {
    const auto e = static_cast<net::DecodeError>(i);
    j[net::decodeErrorName(e)] = r.get(e);
    total += r.get(e);
  }
  j["wrong_direction"] = wrong_direction;
  j["unexpected_peer"] = unexpected_peer;
  j["out_of_order"] = out_of_order;
  j["total"] = total + wrong_direction + unexpected_peer + out_of_order;
  return j;
}

inline RealtimeConfig rtConfig(const Profile& p, const std::string& name, int priority,
                               const std::vector<int>& cpus) {
  return RealtimeConfig{name, priority, cpus, p.realtime.enforce};
}

inline std::string cpuListText(const std::vector<int>& cpus) {
  std::string s;
  for (size_t i = 0; i < cpus.size(); ++i) s += (i ? "," : "") + std::to_string(cpus[i]);
  return s;
}

// Starts a thread that applies `cfg` and then runs `body`; returns once the real-time set-up is
// done, rethrowing its failure here.
template <typename Body>
std::thread startThread(const RealtimeConfig& cfg, Body body) {
  std::promise<void> ready;
  auto ready_f = ready.get_future();
  std::thread t([&ready, cfg, body]() mutable {
    try {
      applyRealtime(cfg);
      ready.set_value();
    } catch (...) {
      ready.set_exception(std::current_exception());
      return;
    }
    body();
  });
  try {
    ready_f.get();
  } catch (...) {
    t.join();
    throw;
  }
  return t;
}

// A thread running `io` until it is stopped (see startThread).
inline std::thread startIoThread(asio::io_context& io, const RealtimeConfig& cfg) {
  return startThread(cfg, [&io] { io.run(); });
}

// CPU time of the whole process (every thread, user and system) over wall time, in percent of
// one CPU, between start() and stop() (or now while running). Real time, whatever clock the
// engine runs on.
class ProcessCpu {
 public:
  void start() noexcept {
    wall0_ = monotonicNs();
    cpu0_ = cpuNs();
  }
  void stop() noexcept {
    wall1_ = monotonicNs();
    cpu1_ = cpuNs();
  }
  [[nodiscard]] double percent() const noexcept {
    const int64_t wall = (wall1_ ? wall1_ : monotonicNs()) - wall0_;
    const int64_t cpu = (cpu1_ ? cpu1_ : cpuNs()) - cpu0_;
    return wall0_ && wall > 0 ? 100.0 * static_cast<double>(cpu) / static_cast<double>(wall) : 0.0;
  }

 private:
  static int64_t cpuNs() noexcept {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
  }
  int64_t wall0_ = 0, wall1_ = 0, cpu0_ = 0, cpu1_ = 0;
};

// What an engine's start() holds for the whole process: the CPUs its threads run on, the memory
// locked (realtime.lock_memory), the CPU latency request (realtime.cpu_dma_latency_us), and the
// process's CPU time from start() to stop(). start() and stop() only.
struct ProcessHold {
  std::vector<int> cpus;
  ProcessCpu cpu;
  bool memory_locked = false;
  std::unique_ptr<CpuLatencyRequest> cpu_latency;

  // Locks memory and requests the CPU latency as the profile says. Throws when enforced and
  // refused.
  void acquire(const Profile& p) {
    if (p.realtime.lock_memory) memory_locked = lockProcessMemory(p.realtime.enforce);
    if (p.realtime.cpu_dma_latency_us >= 0) {
      cpu_latency =
          std::make_unique<CpuLatencyRequest>(p.realtime.cpu_dma_latency_us, p.realtime.enforce);
    }
  }
  // metrics.json's "realtime" object for the engine's real-time thread `t`.
  [[nodiscard]] nlohmann::json realtimeJson(const PeriodicThread& t) const {
    return {{"fifo", t.outcome().fifo},
            {"affinity", t.outcome().affinity},
            {"memory_locked", memory_locked},
            {"cpu_latency_request", cpu_latency != nullptr && cpu_latency->active()},
            {"warning", t.outcome().warning}};
  }
};

}  // namespace tele::detail
