// Bounded single-producer single-consumer ring buffer, wait-free on both ends.
//
// One thread pushes, one thread pops; storage is allocated once in the constructor. The head and
// tail indices live on their own cache lines and each side keeps a cached copy of the other's
// index, so a push or pop touches the shared line only when the cached view runs out
// (the layout of rigtorp/SPSCQueue). perf/threads/spsc_bench compares it with
// boost::lockfree::spsc_queue.
//
//   tele::SpscRing<FtSample> ring(256);   // configure time
//   if (!ring.tryPush(s)) ++dropped;      // producer, real-time safe
//   FtSample s; while (ring.tryPop(s)) {} // consumer, real-time safe
#pragma once

#include <atomic>
#include <bit>
#include <cstddef>
#include <new>
#include <type_traits>
#include <vector>

namespace tele {

inline constexpr size_t kCacheLine = 64;

template <typename T>
class SpscRing {
  static_assert(std::is_copy_assignable_v<T> && std::is_default_constructible_v<T>,
                "ring elements are preallocated and copied in");

 public:
  // Capacity is rounded up to a power of two (at least 2).
  explicit SpscRing(size_t capacity)
      : mask_(std::bit_ceil(capacity < 2 ? size_t{2} : capacity) - 1), slots_(mask_ + 1) {}

  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // Producer: appends a copy of `v`; false when full. Real-time safe.
  [[nodiscard]] bool tryPush(const T& v) noexcept {
    const size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail - cached_head_ > mask_) {
      cached_head_ = head_.load(std::memory_order_acquire);
      if (tail - cached_head_ > mask_) return false;
    }
    slots_[tail & mask_] = v;
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  // Consumer: moves the oldest element into `out`; false when empty. Real-time safe.
  [[nodiscard]] bool tryPop(T& out) noexcept {
    const size_t head = head_.load(std::memory_order_relaxed);
    if (head == cached_tail_) {
      cached_tail_ = tail_.load(std::memory_order_acquire);
      if (head == cached_tail_) return false;
    }
    out = slots_[head & mask_];
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  // Either side: the number of elements, exact only when the other side is idle.
  [[nodiscard]] size_t sizeApprox() const noexcept {
    return tail_.load(std::memory_order_acquire) - head_.load(std::memory_order_acquire);
  }
  [[nodiscard]] bool emptyApprox() const noexcept { return sizeApprox() == 0; }
  [[nodiscard]] size_t capacity() const noexcept { return mask_ + 1; }

 private:
  // Consumer-owned line.
  alignas(kCacheLine) std::atomic<size_t> head_{0};
  size_t cached_tail_ = 0;
  // Producer-owned line.
  alignas(kCacheLine) std::atomic<size_t> tail_{0};
  size_t cached_head_ = 0;
  // Read-mostly line.
  alignas(kCacheLine) const size_t mask_;
  std::vector<T> slots_;
};

}  // namespace tele
