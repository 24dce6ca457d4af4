// Counting on an atomic that one thread writes and any thread reads.
#pragma once

#include <atomic>
#include <cstdint>

namespace tele {

// Counts one event (or `by`) on a counter that only the calling thread writes: a relaxed load and
// store, no read-modify-write instruction needed. Real-time safe.
inline void bump(std::atomic<uint64_t>& a, uint64_t by = 1) noexcept {
  a.store(a.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
}

}  // namespace tele
