// Pieces both engines share: link-state tracking, the side clock and the JSON of reject counts.
#pragma once

#include <time.h>

#include <asio/io_context.hpp>
#include <atomic>
#include <cstdint>
#include <future>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "tele/config/profile.hpp"
#include "tele/core/clock.hpp"
#include "tele/net/wire.hpp"
#include "tele/threads/periodic_thread.hpp"
#include "tele/threads/realtime.hpp"

namespace tele::detail {

// Counts one event (or `by`) on a counter that one thread writes and any thread reads: no
// read-modify-write instruction needed. Real-time safe.
inline void bump(std::atomic<uint64_t>& a, uint64_t by = 1) noexcept {
  a.store(a.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
}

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
  // "connecting" before the first datagram, then "up" or "down".
  [[nodiscard]] const char* state(int64_t now_ns) const noexcept {
    const int64_t last = lastNs();
    if (last == 0) return "connecting";
    return now_ns - last <= timeout_ns_ ? "up" : "down";
  }

 private:
  int64_t timeout_ns_;
  std::atomic<int64_t> last_ns_{0};
};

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

inline nlohmann::json realtimeJson(const PeriodicThread& t, bool memory_locked,
                                   bool cpu_latency_held) {
  return {{"fifo", t.outcome().fifo},
          {"affinity", t.outcome().affinity},
          {"memory_locked", memory_locked},
          {"cpu_latency_request", cpu_latency_held},
          {"warning", t.outcome().warning}};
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
// one CPU, between start() and stop() (or now while running).
class ProcessCpu {
 public:
  void start() noexcept {
    wall0_ = nowNs();
    cpu0_ = cpuNs();
  }
  void stop() noexcept {
    wall1_ = nowNs();
    cpu1_ = cpuNs();
  }
  [[nodiscard]] double percent() const noexcept {
    const int64_t wall = (wall1_ ? wall1_ : nowNs()) - wall0_;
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

}  // namespace tele::detail
