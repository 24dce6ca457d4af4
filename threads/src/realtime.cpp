#include "tele/threads/realtime.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>

#include "tele/core/error.hpp"

namespace tele {

namespace {
thread_local bool t_in_realtime_section = false;
}

bool inRealtimeSection() noexcept {
  return t_in_realtime_section;
}
void setRealtimeSection(bool on) noexcept {
  t_in_realtime_section = on;
}

RealtimeOutcome applyRealtime(const RealtimeConfig& cfg) {
  RealtimeOutcome out;
  std::string warn;
  auto refuse = [&](const std::string& what) {
    if (cfg.enforce) throw RealtimeError("thread '" + cfg.name + "': " + what);
    if (!warn.empty()) warn += "; ";
    warn += what;
  };

  if (!cfg.name.empty()) {
    pthread_setname_np(pthread_self(), cfg.name.substr(0, 15).c_str());
  }
  prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);

  if (!cfg.cpus.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : cfg.cpus) CPU_SET(c, &set);
    const int rc = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
    if (rc == 0) {
      out.affinity = true;
    } else {
      refuse(std::string("CPU affinity refused: ") + std::strerror(rc));
    }
  }

  if (cfg.priority > 0) {
    sched_param sp{};
    sp.sched_priority = cfg.priority;
    const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    if (rc == 0) {
      out.fifo = true;
    } else {
      refuse("SCHED_FIFO priority " + std::to_string(cfg.priority) +
             " refused: " + std::strerror(rc));
    }
  }

  out.warning = warn;
  if (!warn.empty()) spdlog::warn("thread '{}' runs without: {}", cfg.name, warn);
  return out;
}

bool lockProcessMemory(bool enforce) {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) return true;
  const std::string why = std::string("mlockall refused: ") + std::strerror(errno);
  if (enforce) throw RealtimeError(why);
  spdlog::warn("{}; memory may page", why);
  return false;
}

CpuLatencyRequest::CpuLatencyRequest(int us, bool enforce) {
  // The request holds while the descriptor stays open.
  fd_ = ::open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
  const int32_t value = us;
  if (fd_ >= 0 && ::write(fd_, &value, sizeof value) != static_cast<ssize_t>(sizeof value)) {
    ::close(fd_);
    fd_ = -1;
  }
  if (fd_ < 0) {
    const std::string why =
        std::string("CPU latency request (/dev/cpu_dma_latency) refused: ") + std::strerror(errno);
    if (enforce) throw RealtimeError(why);
    spdlog::warn("{}; CPUs may enter deep idle states", why);
  }
}

CpuLatencyRequest::~CpuLatencyRequest() {
  if (fd_ >= 0) ::close(fd_);
}

void prefaultStack(size_t bytes) {
  // A volatile buffer so the compiler cannot drop the writes.
  auto* buf = static_cast<volatile char*>(__builtin_alloca(bytes));
  for (size_t i = 0; i < bytes; i += 4096) buf[i] = 0;
}

std::vector<int> onlineCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &set)) cpus.push_back(c);
  }
  return cpus;
}

std::vector<int> parseCpuList(const std::string& text, const std::string& what) {
  std::vector<int> cpus;
  if (text.empty()) return cpus;
  std::stringstream ss(text);
  std::string item;
  const int ncpu = CPU_SETSIZE;
  auto bad = [&] {
    return ConfigError(what + ": bad CPU list '" + text +
                       "' (expected e.g. \"0\", \"0,1\", \"0-3\")");
  };
  while (std::getline(ss, item, ',')) {
    int a = -1;
    int b = -1;
    char dash = 0;
    std::stringstream is(item);
    if (!(is >> a)) throw bad();
    if (is >> dash) {
      if (dash != '-' || !(is >> b)) throw bad();
    } else {
      b = a;
    }
    std::string rest;
    if (is >> rest) throw bad();
    if (a < 0 || b < a || b >= ncpu) throw bad();
    for (int c = a; c <= b; ++c) cpus.push_back(c);
  }
  return cpus;
}

}  // namespace tele
