// The master's account of the FT stream, on its receive thread: which samples go on to the haptic
// loop, and how many the link lost.
//
// Only a sample newer (by index) than every one before is taken: a late or duplicated one would
// render an older force. An older index after the stream has been silent for `restart_silence_ns`
// starts a new stream (the slave restarted and counts from 0 again); what the old stream lost is
// kept. Lost samples are the gaps in the indices taken.
//
//   tele::FtStreamAccounting stream(msToNs(profile.safety.link_timeout_ms));
//   if (stream.accept(sample.sample_index, arrival_ns)) hand_to_haptic_loop(sample);
//
// One thread calls accept(); any thread reads the counts. Real-time safe.
#pragma once

#include <atomic>
#include <cstdint>

#include "tele/core/counter.hpp"

namespace tele {

class FtStreamAccounting {
 public:
  explicit FtStreamAccounting(int64_t restart_silence_ns) noexcept
      : restart_silence_ns_(restart_silence_ns) {}

  // True when the sample `index`, arrived at `t_ns`, is to be rendered.
  bool accept(uint64_t index, int64_t t_ns) noexcept {
    if (have_first_ && index <= highest_) {
      if (t_ns - last_accept_ns_ <= restart_silence_ns_) {
        bump(out_of_order_);
        return false;
      }
      lost_before_ += highest_ - first_ + 1 - accepted_stream_;
      have_first_ = false;
      bump(resets_);
    }
    if (!have_first_) {
      first_ = index;
      accepted_stream_ = 0;
      have_first_ = true;
    }
    highest_ = index;
    last_accept_ns_ = t_ns;
    ++accepted_stream_;
    bump(accepted_);
    lost_.store(lost_before_ + (highest_ - first_ + 1 - accepted_stream_),
                std::memory_order_relaxed);
    return true;
  }

  [[nodiscard]] uint64_t accepted() const noexcept { return accepted_.load(); }
  [[nodiscard]] uint64_t lost() const noexcept { return lost_.load(std::memory_order_relaxed); }
  [[nodiscard]] uint64_t outOfOrder() const noexcept { return out_of_order_.load(); }
  [[nodiscard]] uint64_t resets() const noexcept { return resets_.load(); }

 private:
  int64_t restart_silence_ns_;
  // The receiving thread's.
  bool have_first_ = false;
  uint64_t first_ = 0;            // the current stream's first index taken
  uint64_t highest_ = 0;          // its newest
  uint64_t accepted_stream_ = 0;  // samples taken of it
  uint64_t lost_before_ = 0;      // lost by the streams before it
  int64_t last_accept_ns_ = 0;
  // Any thread reads.
  std::atomic<uint64_t> accepted_{0};
  std::atomic<uint64_t> lost_{0};
  std::atomic<uint64_t> out_of_order_{0};
  std::atomic<uint64_t> resets_{0};
};

}  // namespace tele
