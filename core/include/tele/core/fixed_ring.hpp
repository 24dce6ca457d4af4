// A ring of the newest values, of a capacity fixed when it is made: the history the engines keep
// of frames, samples and pending work. For one thread (tele::SpscRing hands values between two).
//
//   tele::FixedRing<Sample> recent(1024);   // allocates here, never again
//   if (!recent.push(s)) ++overwritten;     // full: the oldest made room
//   for (size_t i = 0; i < recent.size(); ++i) use(recent.back(i));   // newest first
//   while (!recent.empty() && due(recent.front())) recent.popFront(); // or as a FIFO
//
// Real-time safe after construction: no allocation, no lock, no throw.
#pragma once

#include <cassert>
#include <cstddef>
#include <vector>

namespace tele {

template <class T>
class FixedRing {
 public:
  explicit FixedRing(size_t capacity) : v_(capacity) { assert(capacity > 0); }

  // Appends x as the newest. Full, it overwrites the oldest and returns false.
  bool push(const T& x) noexcept {
    v_[(head_ + size_) % v_.size()] = x;
    if (size_ < v_.size()) {
      ++size_;
      return true;
    }
    head_ = (head_ + 1) % v_.size();
    return false;
  }
  // The oldest; the ring must not be empty.
  [[nodiscard]] const T& front() const noexcept { return v_[head_]; }
  // Drops the oldest; the ring must not be empty.
  void popFront() noexcept {
    head_ = (head_ + 1) % v_.size();
    --size_;
  }
  // The i-th oldest (0: the oldest), i < size().
  [[nodiscard]] const T& operator[](size_t i) const noexcept { return v_[(head_ + i) % v_.size()]; }
  // The i-th newest (0: the newest), i < size().
  [[nodiscard]] const T& back(size_t i = 0) const noexcept {
    return v_[(head_ + size_ - 1 - i) % v_.size()];
  }
  void clear() noexcept { head_ = size_ = 0; }

  [[nodiscard]] size_t size() const noexcept { return size_; }
  [[nodiscard]] size_t capacity() const noexcept { return v_.size(); }
  [[nodiscard]] bool empty() const noexcept { return size_ == 0; }
  [[nodiscard]] bool full() const noexcept { return size_ == v_.size(); }

  // The storage (capacity() values, value-initialised until written) and where the next push
  // writes: read from there, it is the last capacity() values oldest first, the unwritten ones
  // leading (for a reader that takes both, such as ImGui::PlotLines' values and values_offset).
  [[nodiscard]] const T* data() const noexcept { return v_.data(); }
  [[nodiscard]] size_t writeIndex() const noexcept { return (head_ + size_) % v_.size(); }

 private:
  std::vector<T> v_;
  size_t head_ = 0;  // the oldest
  size_t size_ = 0;
};

}  // namespace tele
