// A doorbell: lets a consumer thread sleep until its producer has pushed something into a
// lock-free queue (SpscRing), instead of spinning or polling. A futex through C++20 atomic
// wait/notify: ring() costs one atomic add and, only when someone sleeps, one wake-up.
//
// The consumer takes a ticket before it looks at the queue, so a push between the look and the
// sleep is never missed:
//
//   // producer                          // consumer
//   ring.tryPush(x);                     for (;;) {
//   bell.ring();                           const uint32_t t = bell.ticket();
//                                          if (ring.tryPop(x)) { use(x); continue; }
//                                          bell.waitPast(t);   // sleeps unless rung since t
//                                        }
#pragma once

#include <atomic>
#include <cstdint>

namespace tele {

class Doorbell {
 public:
  // Wakes a waiter (if any). Lock-free; not for the real-time loops (it may enter the kernel).
  void ring() noexcept {
    count_.fetch_add(1, std::memory_order_release);
    count_.notify_all();
  }
  // The current count, to pass to waitPast(). Real-time safe.
  [[nodiscard]] uint32_t ticket() const noexcept { return count_.load(std::memory_order_acquire); }
  // Blocks until ring() has been called since `ticket` was taken (returns at once if it has).
  void waitPast(uint32_t ticket) const noexcept { count_.wait(ticket, std::memory_order_acquire); }

 private:
  std::atomic<uint32_t> count_{0};
};

}  // namespace tele
