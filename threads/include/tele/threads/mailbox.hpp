// Latest-value mailbox: one writer publishes a state, any number of readers take the newest.
//
// A sequence lock over atomic words: write() never waits; read() retries only while a write is
// in progress (a few ns) and never sees a torn value. For state such as the link estimate, the
// newest hand pose or the peer address, where only the latest value matters.
//
//   tele::Mailbox<LinkEstimate> link;
//   link.write(estimate);                    // writer, real-time safe
//   LinkEstimate e; if (link.read(e)) ...    // reader, real-time safe; false until first write
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace tele {

template <typename T>
class Mailbox {
  // Values are copied bytewise: trivially copyable types, or aggregates of fixed-size Eigen
  // values (not formally trivially copyable, but plain arrays of scalars).
  static_assert(std::is_trivially_destructible_v<T> && std::is_copy_constructible_v<T>,
                "mailbox values are copied bytewise");
  static constexpr size_t kWords = (sizeof(T) + sizeof(uint64_t) - 1) / sizeof(uint64_t);
  static constexpr int kMaxAttempts = 64;

 public:
  // Publishes `v`. Single writer. Real-time safe.
  void write(const T& v) noexcept {
    std::array<uint64_t, kWords> buf{};
    std::memcpy(buf.data(), static_cast<const void*>(&v), sizeof(T));
    const uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    // Release stores (not a fence, which ThreadSanitizer rejects; the same code on x86): a reader
    // that sees any word of this write also sees the odd sequence number and retries.
    for (size_t i = 0; i < kWords; ++i) words_[i].store(buf[i], std::memory_order_release);
    seq_.store(s + 2, std::memory_order_release);
  }

  // Copies the newest value into `out`. False if nothing was ever written, or if a write was in
  // progress for kMaxAttempts tries (the caller keeps its previous value). Real-time safe.
  [[nodiscard]] bool read(T& out) const noexcept {
    uint64_t version = 0;
    return read(out, version);
  }

  // Copies the newest value into `out` only when one was published since the version in `seen`
  // (which it then advances to that value's): each value is taken once. Real-time safe.
  [[nodiscard]] bool readNew(uint64_t& seen, T& out) const noexcept {
    if (version() == seen) return false;
    uint64_t v = 0;
    T value;
    if (!read(value, v) || v == seen) return false;
    out = value;
    seen = v;
    return true;
  }

  // Number of writes so far; changes when a new value is published.
  [[nodiscard]] uint64_t version() const noexcept {
    return seq_.load(std::memory_order_acquire) / 2;
  }

 private:
  // read(), with the version of the value it copied.
  bool read(T& out, uint64_t& version_out) const noexcept {
    std::array<uint64_t, kWords> buf{};
    // Bounded: a writer preempted mid-write by a higher-priority reader on its CPU would
    // otherwise make the reader spin until the writer runs again.
    for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
      const uint64_t s1 = seq_.load(std::memory_order_acquire);
      if (s1 == 0) return false;
      if (s1 & 1u) continue;
      for (size_t i = 0; i < kWords; ++i) buf[i] = words_[i].load(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s1) {
        std::memcpy(static_cast<void*>(&out), buf.data(), sizeof(T));
        version_out = s1 / 2;
        return true;
      }
    }
    return false;
  }

  std::atomic<uint64_t> seq_{0};
  std::array<std::atomic<uint64_t>, kWords> words_{};
};

}  // namespace tele
