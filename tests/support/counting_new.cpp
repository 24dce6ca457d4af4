#include "counting_new.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<long> g_new_calls{0};
}  // namespace

// Counting replacements of the global allocation functions (the array and nothrow forms forward
// to these).
void* operator new(std::size_t n) {
  g_new_calls.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}

namespace tele::test {

long newCalls() noexcept {
  return g_new_calls.load(std::memory_order_relaxed);
}

}  // namespace tele::test
