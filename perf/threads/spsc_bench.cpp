// tele::SpscRing against boost::lockfree::spsc_queue (run-time and compile-time capacity), all
// holding 1024 uint64_t items:
//   singleThread  one thread pushes a batch of 64 then pops it (the cost of the operations alone)
//   stream        a producer thread streams to a consumer thread (items/s across two cores)
//   pingPong      round trip through two queues between two threads (hand-off latency, ns)
// Two-thread benchmarks pin the two threads to the first two CPUs this process may use.
//
//   spsc_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <pthread.h>
#include <sched.h>

#include <atomic>
#include <boost/lockfree/spsc_queue.hpp>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

#include "bench_version.hpp"
#include "tele/threads/spsc_ring.hpp"

namespace {

using Item = uint64_t;
constexpr size_t kCapacity = 1024;
constexpr int kBatch = 64;

// The three queues behind one interface.
struct TeleRing {
  tele::SpscRing<Item> q{kCapacity};
  bool push(Item v) noexcept { return q.tryPush(v); }
  bool pop(Item& v) noexcept { return q.tryPop(v); }
};

struct BoostRuntime {
  boost::lockfree::spsc_queue<Item> q{kCapacity};
  bool push(Item v) noexcept { return q.push(v); }
  bool pop(Item& v) noexcept { return q.pop(v); }
};

struct BoostFixed {
  // capacity<N> keeps one slot empty, so N = 1024 + 1 holds 1024 items like the others.
  boost::lockfree::spsc_queue<Item, boost::lockfree::capacity<kCapacity + 1>> q;
  bool push(Item v) noexcept { return q.push(v); }
  bool pop(Item& v) noexcept { return q.pop(v); }
};

inline void cpuRelax() noexcept {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield" ::: "memory");
#endif
}

// Spins with a pause; yields now and then so a machine with fewer CPUs than threads still moves.
class Backoff {
 public:
  void operator()() noexcept {
    if (++spins_ < kSpinsBeforeYield) {
      cpuRelax();
    } else {
      spins_ = 0;
      std::this_thread::yield();
    }
  }

 private:
  static constexpr int kSpinsBeforeYield = 4096;
  int spins_ = 0;
};

std::vector<int> allowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &set)) cpus.push_back(c);
  }
  return cpus;
}

void pinSelf(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
}

// Pins the benchmark thread to the first allowed CPU and tells which CPU the peer should use;
// restores the benchmark thread's affinity on destruction.
class TwoCpus {
 public:
  TwoCpus() {
    CPU_ZERO(&saved_);
    pthread_getaffinity_np(pthread_self(), sizeof(saved_), &saved_);
    const auto cpus = allowedCpus();
    if (cpus.size() >= 2) {
      pinSelf(cpus[0]);
      peer_ = cpus[1];
    }
  }
  ~TwoCpus() { pthread_setaffinity_np(pthread_self(), sizeof(saved_), &saved_); }
  TwoCpus(const TwoCpus&) = delete;
  TwoCpus& operator=(const TwoCpus&) = delete;

  void pinPeer() const {
    if (peer_ >= 0) pinSelf(peer_);
  }

 private:
  cpu_set_t saved_;
  int peer_ = -1;
};

template <typename Q>
void singleThread(benchmark::State& state) {
  auto q = std::make_unique<Q>();
  Item seq = 0;
  Item next = 0;
  bool ok = true;
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) ok = q->push(seq++) && ok;
    Item v = 0;
    for (int i = 0; i < kBatch; ++i) {
      ok = q->pop(v) && ok;
      ok = ok && v == next++;
    }
  }
  benchmark::DoNotOptimize(ok);
  if (!ok) state.SkipWithError("lost or reordered items");
  state.SetItemsProcessed(state.iterations() * kBatch);
}

template <typename Q>
void stream(benchmark::State& state) {
  auto q = std::make_unique<Q>();
  TwoCpus cpus;
  std::atomic<bool> producing{true};
  std::atomic<uint64_t> received{0};
  std::atomic<uint64_t> out_of_order{0};

  std::thread consumer([&] {
    cpus.pinPeer();
    Backoff backoff;
    uint64_t next = 0;
    uint64_t bad = 0;
    Item v = 0;
    for (;;) {
      if (q->pop(v)) {
        bad += v != next;
        ++next;
      } else if (!producing.load(std::memory_order_acquire)) {
        if (!q->pop(v)) break;  // drained
        bad += v != next;
        ++next;
      } else {
        backoff();
      }
    }
    received.store(next);
    out_of_order.store(bad);
  });

  Item seq = 0;
  Backoff backoff;
  for (auto _ : state) {
    for (int i = 0; i < kBatch; ++i) {
      while (!q->push(seq)) backoff();
      ++seq;
    }
  }
  producing.store(false, std::memory_order_release);
  consumer.join();

  if (received.load() != seq || out_of_order.load() != 0) {
    state.SkipWithError("lost or reordered items");
  }
  state.SetItemsProcessed(static_cast<int64_t>(seq));
}

template <typename Q>
void pingPong(benchmark::State& state) {
  auto ping = std::make_unique<Q>();
  auto pong = std::make_unique<Q>();
  TwoCpus cpus;
  std::atomic<bool> running{true};

  std::thread echo([&] {
    cpus.pinPeer();
    Backoff backoff;
    Item v = 0;
    while (running.load(std::memory_order_relaxed)) {
      if (ping->pop(v)) {
        while (!pong->push(v)) backoff();
      } else {
        backoff();
      }
    }
  });

  Item seq = 0;
  bool ok = true;
  Backoff backoff;
  for (auto _ : state) {
    while (!ping->push(seq)) backoff();
    Item back = 0;
    while (!pong->pop(back)) backoff();
    ok = ok && back == seq;
    ++seq;
  }
  running.store(false);
  echo.join();

  if (!ok) state.SkipWithError("echo returned the wrong item");
  state.SetItemsProcessed(state.iterations());  // round trips per second
  state.SetLabel("time = one round trip");
}

}  // namespace

BENCHMARK_TEMPLATE(singleThread, TeleRing);
BENCHMARK_TEMPLATE(singleThread, BoostRuntime);
BENCHMARK_TEMPLATE(singleThread, BoostFixed);
BENCHMARK_TEMPLATE(stream, TeleRing)->UseRealTime();
BENCHMARK_TEMPLATE(stream, BoostRuntime)->UseRealTime();
BENCHMARK_TEMPLATE(stream, BoostFixed)->UseRealTime();
BENCHMARK_TEMPLATE(pingPong, TeleRing)->UseRealTime();
BENCHMARK_TEMPLATE(pingPong, BoostRuntime)->UseRealTime();
BENCHMARK_TEMPLATE(pingPong, BoostFixed)->UseRealTime();

int main(int argc, char** argv) {
  return tele::perf::benchmarkMain(argc, argv, "spsc_bench");
}
