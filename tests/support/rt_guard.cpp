// Interposers of the real-time guard (see rt_guard.hpp). Link this file into a test executable
// (not into a shared library): the executable's definitions of malloc, pthread_mutex_lock, ...
// then take precedence over glibc's for every caller in the process, libstdc++ included.
//
// Rules for the code below: never allocate, lock, print or throw. Allocation forwards to glibc's
// exported __libc_* entry points (no dlsym); the lock, wait and stdio forwards are resolved
// once with dlsym/dlvsym(RTLD_NEXT), which itself does not call the public lock functions.
#include "rt_guard.hpp"

#include <atomic>
#include <cstddef>

#if TELE_RT_GUARD_ENABLED

#include <dlfcn.h>
#include <malloc.h>
#include <pthread.h>
#include <semaphore.h>
#include <unistd.h>

#include <cerrno>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <new>

// glibc's exported implementations (GLIBC_2.2.5 default versions, so they link normally).
extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t n, size_t size);
void* __libc_realloc(void* p, size_t size);
void __libc_free(void* p);
void* __libc_memalign(size_t alignment, size_t size);
void* __libc_valloc(size_t size);
void* __libc_pvalloc(size_t size);
ssize_t __write(int fd, const void* buf, size_t n);
size_t _IO_fwrite(const void* p, size_t size, size_t n, FILE* f);
int _IO_fputs(const char* s, FILE* f);
int _IO_puts(const char* s);
}

namespace {

enum Kind : int { kAlloc, kDealloc, kLock, kWait, kIo, kKinds };

struct alignas(64) Counter {
  std::atomic<uint64_t> n{0};
};

// Constant-initialized, so valid for calls made before any constructor runs.
Counter g_counts[kKinds];
std::atomic<uint64_t> g_probe_hits{0};
thread_local bool t_probing = false;

inline void note(Kind k) noexcept {
  if (tele::inRealtimeSection()) [[unlikely]] {
    g_counts[k].n.fetch_add(1, std::memory_order_relaxed);
  }
}

inline bool powerOfTwo(size_t v) noexcept {
  return v != 0 && (v & (v - 1)) == 0;
}

// The next definition of a libc function, resolved on first use; aborts (no message: nothing
// may print here) if it cannot be found, which would mean a libc this guard does not know.
template <typename Fn>
class NextFn {
 public:
  constexpr NextFn(const char* name, const char* version) noexcept
      : name_(name), version_(version) {}

  Fn get() noexcept {
    Fn f = fn_.load(std::memory_order_acquire);
    if (f == nullptr) [[unlikely]] {
      void* sym =
          version_ != nullptr ? dlvsym(RTLD_NEXT, name_, version_) : dlsym(RTLD_NEXT, name_);
      if (sym == nullptr) std::abort();
      std::memcpy(&f, &sym, sizeof(f));
      fn_.store(f, std::memory_order_release);
    }
    return f;
  }

 private:
  std::atomic<Fn> fn_{nullptr};
  const char* name_;
  const char* version_;
};

using MutexFn = int (*)(pthread_mutex_t*);
using MutexTimedFn = int (*)(pthread_mutex_t*, const timespec*);
using MutexClockFn = int (*)(pthread_mutex_t*, clockid_t, const timespec*);
using RwlockFn = int (*)(pthread_rwlock_t*);
using CondWaitFn = int (*)(pthread_cond_t*, pthread_mutex_t*);
using CondTimedWaitFn = int (*)(pthread_cond_t*, pthread_mutex_t*, const timespec*);
using CondClockWaitFn = int (*)(pthread_cond_t*, pthread_mutex_t*, clockid_t, const timespec*);
using SemFn = int (*)(sem_t*);
using SemTimedFn = int (*)(sem_t*, const timespec*);

constinit NextFn<MutexFn> g_mutex_lock{"pthread_mutex_lock", nullptr};
constinit NextFn<MutexFn> g_mutex_trylock{"pthread_mutex_trylock", nullptr};
constinit NextFn<MutexTimedFn> g_mutex_timedlock{"pthread_mutex_timedlock", nullptr};
constinit NextFn<MutexClockFn> g_mutex_clocklock{"pthread_mutex_clocklock", nullptr};
constinit NextFn<RwlockFn> g_rwlock_rdlock{"pthread_rwlock_rdlock", nullptr};
constinit NextFn<RwlockFn> g_rwlock_wrlock{"pthread_rwlock_wrlock", nullptr};
constinit NextFn<RwlockFn> g_rwlock_tryrdlock{"pthread_rwlock_tryrdlock", nullptr};
constinit NextFn<RwlockFn> g_rwlock_trywrlock{"pthread_rwlock_trywrlock", nullptr};
// pthread_cond_wait/timedwait also have an old GLIBC_2.2.5 ABI, which plain dlsym may return.
constinit NextFn<CondWaitFn> g_cond_wait{"pthread_cond_wait", "GLIBC_2.3.2"};
constinit NextFn<CondTimedWaitFn> g_cond_timedwait{"pthread_cond_timedwait", "GLIBC_2.3.2"};
// std::condition_variable::wait_for/wait_until on steady_clock use this one.
constinit NextFn<CondClockWaitFn> g_cond_clockwait{"pthread_cond_clockwait", nullptr};
constinit NextFn<SemFn> g_sem_wait{"sem_wait", nullptr};
constinit NextFn<SemTimedFn> g_sem_timedwait{"sem_timedwait", nullptr};

// Resolve everything up front, so that the first lock taken inside a test is a plain forward.
[[gnu::constructor]] void resolveAll() noexcept {
  (void)g_mutex_lock.get();
  (void)g_mutex_trylock.get();
  (void)g_mutex_timedlock.get();
  (void)g_mutex_clocklock.get();
  (void)g_rwlock_rdlock.get();
  (void)g_rwlock_wrlock.get();
  (void)g_rwlock_tryrdlock.get();
  (void)g_rwlock_trywrlock.get();
  (void)g_cond_wait.get();
  (void)g_cond_timedwait.get();
  (void)g_cond_clockwait.get();
  (void)g_sem_wait.get();
  (void)g_sem_timedwait.get();
}

}  // namespace

// ---- Interposers ---------------------------------------------------------------------------

extern "C" {

void* malloc(size_t size) noexcept {
  if (t_probing) [[unlikely]]
    g_probe_hits.fetch_add(1, std::memory_order_relaxed);
  note(kAlloc);
  return __libc_malloc(size);
}

void* calloc(size_t n, size_t size) noexcept {
  note(kAlloc);
  return __libc_calloc(n, size);
}

void* realloc(void* p, size_t size) noexcept {
  note(kAlloc);
  return __libc_realloc(p, size);
}

void free(void* p) noexcept {
  if (p == nullptr) return;
  note(kDealloc);
  __libc_free(p);
}

void* aligned_alloc(size_t alignment, size_t size) noexcept {
  note(kAlloc);
  if (!powerOfTwo(alignment)) {
    errno = EINVAL;
    return nullptr;
  }
  return __libc_memalign(alignment, size);
}

int posix_memalign(void** out, size_t alignment, size_t size) noexcept {
  note(kAlloc);
  if (alignment % sizeof(void*) != 0 || !powerOfTwo(alignment)) return EINVAL;
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}

void* memalign(size_t alignment, size_t size) noexcept {
  note(kAlloc);
  return __libc_memalign(alignment, size);
}

void* valloc(size_t size) noexcept {
  note(kAlloc);
  return __libc_valloc(size);
}

void* pvalloc(size_t size) noexcept {
  note(kAlloc);
  return __libc_pvalloc(size);
}

int pthread_mutex_lock(pthread_mutex_t* m) noexcept {
  note(kLock);
  return g_mutex_lock.get()(m);
}

int pthread_mutex_trylock(pthread_mutex_t* m) noexcept {
  note(kLock);
  return g_mutex_trylock.get()(m);
}

int pthread_mutex_timedlock(pthread_mutex_t* m, const timespec* abstime) noexcept {
  note(kLock);
  return g_mutex_timedlock.get()(m, abstime);
}

int pthread_mutex_clocklock(pthread_mutex_t* m, clockid_t clock, const timespec* abstime) noexcept {
  note(kLock);
  return g_mutex_clocklock.get()(m, clock, abstime);
}

int pthread_rwlock_rdlock(pthread_rwlock_t* l) noexcept {
  note(kLock);
  return g_rwlock_rdlock.get()(l);
}

int pthread_rwlock_wrlock(pthread_rwlock_t* l) noexcept {
  note(kLock);
  return g_rwlock_wrlock.get()(l);
}

int pthread_rwlock_tryrdlock(pthread_rwlock_t* l) noexcept {
  note(kLock);
  return g_rwlock_tryrdlock.get()(l);
}

int pthread_rwlock_trywrlock(pthread_rwlock_t* l) noexcept {
  note(kLock);
  return g_rwlock_trywrlock.get()(l);
}

int pthread_cond_wait(pthread_cond_t* c, pthread_mutex_t* m) {
  note(kWait);
  return g_cond_wait.get()(c, m);
}

int pthread_cond_timedwait(pthread_cond_t* c, pthread_mutex_t* m, const timespec* abstime) {
  note(kWait);
  return g_cond_timedwait.get()(c, m, abstime);
}

int pthread_cond_clockwait(pthread_cond_t* c, pthread_mutex_t* m, clockid_t clock,
                           const timespec* abstime) {
  note(kWait);
  return g_cond_clockwait.get()(c, m, clock, abstime);
}

int sem_wait(sem_t* s) {
  note(kWait);
  return g_sem_wait.get()(s);
}

int sem_timedwait(sem_t* s, const timespec* abstime) {
  note(kWait);
  return g_sem_timedwait.get()(s, abstime);
}

ssize_t write(int fd, const void* buf, size_t n) {
  note(kIo);
  return __write(fd, buf, n);
}

size_t fwrite(const void* p, size_t size, size_t n, FILE* f) {
  note(kIo);
  return _IO_fwrite(p, size, n, f);
}

int fputs(const char* s, FILE* f) {
  note(kIo);
  return _IO_fputs(s, f);
}

int puts(const char* s) {
  note(kIo);
  return _IO_puts(s);
}

int printf(const char* format, ...) {
  note(kIo);
  va_list args;
  va_start(args, format);
  const int n = std::vprintf(format, args);
  va_end(args);
  return n;
}

int fprintf(FILE* f, const char* format, ...) {
  note(kIo);
  va_list args;
  va_start(args, format);
  const int n = std::vfprintf(f, format, args);
  va_end(args);
  return n;
}

}  // extern "C"

namespace tele::test {

RtGuardCounts rtGuardCounts() noexcept {
  RtGuardCounts c;
  c.alloc = g_counts[kAlloc].n.load(std::memory_order_relaxed);
  c.dealloc = g_counts[kDealloc].n.load(std::memory_order_relaxed);
  c.lock = g_counts[kLock].n.load(std::memory_order_relaxed);
  c.wait = g_counts[kWait].n.load(std::memory_order_relaxed);
  c.io = g_counts[kIo].n.load(std::memory_order_relaxed);
  return c;
}

void rtGuardReset() noexcept {
  for (auto& c : g_counts) c.n.store(0, std::memory_order_relaxed);
}

bool rtGuardActive() noexcept {
  static const bool active = [] {
    // operator new lives in libstdc++.so and calls malloc through the PLT: if the probe arrives
    // here, calls from shared libraries are interposed too.
    t_probing = true;
    void* p = ::operator new(8, std::nothrow);
    t_probing = false;
    asm volatile("" : : "g"(p) : "memory");  // keep the allocation
    ::operator delete(p);
    return g_probe_hits.load(std::memory_order_relaxed) > 0;
  }();
  return active;
}

const char* rtGuardStatus() noexcept {
  return rtGuardActive() ? "rt_guard: active (allocations, locks, waits and writes counted)"
                         : "rt_guard: compiled in, but the probe allocation did not reach the "
                           "interposer (link rt_guard.cpp into the executable itself)";
}

}  // namespace tele::test

#else  // !TELE_RT_GUARD_ENABLED

namespace tele::test {

RtGuardCounts rtGuardCounts() noexcept {
  return {};
}
void rtGuardReset() noexcept {}
bool rtGuardActive() noexcept {
  return false;
}
const char* rtGuardStatus() noexcept {
  return "rt_guard: compiled out (AddressSanitizer/ThreadSanitizer intercept malloc and the "
         "pthread calls themselves); real-time violation checks are skipped";
}

}  // namespace tele::test

#endif  // TELE_RT_GUARD_ENABLED
