// Real-time set-up of a thread and of the process: SCHED_FIFO priority, CPU affinity, memory
// locking. Each request that the system refuses is logged and the thread runs on without it,
// unless `enforce` is set, in which case set-up throws tele::RealtimeError (the libfranka
// RealtimeConfig idea). Call these before a loop starts, never inside it.
//
//   tele::RealtimeConfig rt{.name = "haptic", .priority = 80, .cpus = {1}};
//   tele::applyRealtime(rt);   // on the thread being configured
#pragma once

#include <string>
#include <vector>

namespace tele {

struct RealtimeConfig {
  std::string name;       // thread name (15 characters are kept), used in logs
  int priority = 0;       // SCHED_FIFO priority 1..99; 0 keeps SCHED_OTHER
  std::vector<int> cpus;  // CPUs the thread may run on; empty: any
  bool enforce = false;   // a refused request is fatal instead of a warning
};

// What applyRealtime obtained.
struct RealtimeOutcome {
  bool fifo = false;
  bool affinity = false;
  std::string warning;  // empty when everything asked for was granted
};

// Applies `cfg` to the calling thread; also sets a 1 ns timer slack so deadlines are met as
// precisely as the kernel allows. Throws tele::RealtimeError when cfg.enforce and a request fails.
RealtimeOutcome applyRealtime(const RealtimeConfig& cfg);

// mlockall(MCL_CURRENT | MCL_FUTURE) for the process. Returns false (and logs) when refused and
// not enforced; throws tele::RealtimeError when refused and enforced.
bool lockProcessMemory(bool enforce);

// Keeps the CPUs out of idle states whose exit latency exceeds `us` µs (the kernel's PM QoS
// request, /dev/cpu_dma_latency) for as long as the object lives, as cyclictest does. On a VM
// whose guest idles by halting, this is what keeps a 1 kHz loop's wake latency low. Refused
// (no device, no permission): logged, or tele::RealtimeError when `enforce`.
class CpuLatencyRequest {
 public:
  CpuLatencyRequest(int us, bool enforce);
  ~CpuLatencyRequest();
  CpuLatencyRequest(const CpuLatencyRequest&) = delete;
  CpuLatencyRequest& operator=(const CpuLatencyRequest&) = delete;
  [[nodiscard]] bool active() const noexcept { return fd_ >= 0; }

 private:
  int fd_ = -1;
};

// Touches `bytes` of stack so the loop never page-faults on it.
void prefaultStack(size_t bytes = 256 * 1024);

// Parses a CPU list such as "0", "0,1" or "0-3". Throws tele::ConfigError naming `what`.
std::vector<int> parseCpuList(const std::string& text, const std::string& what);

// The CPUs this process may run on (its affinity mask at the time of the call), ascending.
std::vector<int> onlineCpus();

// Real-time section marker: true on a thread while it runs its real-time loop body. Tests
// interpose malloc and mutex calls and fail when they happen inside a section.
bool inRealtimeSection() noexcept;
void setRealtimeSection(bool on) noexcept;

}  // namespace tele
