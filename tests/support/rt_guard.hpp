// Real-time guard for tests: catches allocations, locks, blocking waits and stdio writes made on a
// thread while it is inside a real-time section (tele::inRealtimeSection(), which PeriodicThread
// sets around each tick).
//
// rt_guard.cpp interposes malloc & co., the pthread mutex/rwlock/condvar calls, sem_wait and the
// write/fwrite/printf family in the test executable that links it. Each call made inside a section
// is counted (atomically, by kind) and forwarded to glibc; outside a section the interposers only
// forward. Tests reset the counts, run real-time code, then check that the counts stayed zero.
//
// The interposers cannot coexist with AddressSanitizer or ThreadSanitizer, which intercept the
// same functions: under those they are compiled out, rtGuardActive() is false and tests that rely
// on the guard must skip (see kRtGuardCompiled for doctest::skip).
//
//   tele::test::rtGuardReset();
//   { tele::test::RtSection s; run_real_time_code(); }
//   CHECK(tele::test::rtGuardCounts().total() == 0);
#pragma once

#include <cstdint>
#include <cstdlib>

#include "tele/threads/realtime.hpp"

#if !defined(__linux__) || !defined(__GLIBC__)
#define TELE_RT_GUARD_ENABLED 0
#elif defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define TELE_RT_GUARD_ENABLED 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define TELE_RT_GUARD_ENABLED 0
#endif
#endif
#ifndef TELE_RT_GUARD_ENABLED
#define TELE_RT_GUARD_ENABLED 1
#endif

namespace tele::test {

// Whether this build compiles the interposers (false under ASan/TSan/MSan and off glibc).
inline constexpr bool kRtGuardCompiled = TELE_RT_GUARD_ENABLED != 0;

// Violations counted since the last rtGuardReset(), all threads together.
struct RtGuardCounts {
  uint64_t alloc = 0;    // malloc, calloc, realloc, aligned_alloc, posix_memalign, memalign,
                         // valloc, pvalloc (and so operator new)
  uint64_t dealloc = 0;  // free of a non-null pointer (and so operator delete)
  uint64_t lock = 0;     // pthread_mutex_lock/trylock/timedlock/clocklock,
                         // pthread_rwlock_rdlock/wrlock/tryrdlock/trywrlock (std::mutex & co.)
  uint64_t wait = 0;     // pthread_cond_wait/timedwait/clockwait (std::condition_variable),
                         // sem_wait/timedwait
  uint64_t io = 0;       // write, fwrite, fputs, puts, printf, fprintf (not std::cout's putc)

  [[nodiscard]] uint64_t total() const noexcept { return alloc + dealloc + lock + wait + io; }
};

// Current counts. Never allocates.
[[nodiscard]] RtGuardCounts rtGuardCounts() noexcept;
// Sets every count to zero.
void rtGuardReset() noexcept;
// True when the interposers are compiled in and calls from this executable reach them (checked
// once with a probe allocation).
[[nodiscard]] bool rtGuardActive() noexcept;
// One line for a test log: active, or why not.
[[nodiscard]] const char* rtGuardStatus() noexcept;

// Marks the calling thread as inside a real-time section for the scope (as a tick does).
class RtSection {
 public:
  RtSection() noexcept { setRealtimeSection(true); }
  ~RtSection() { setRealtimeSection(false); }
  RtSection(const RtSection&) = delete;
  RtSection& operator=(const RtSection&) = delete;
};

}  // namespace tele::test
