// The master's video path: video socket -> reassembly -> JPEG slot queue -> decode into a
// preallocated frame pool -> render (compose the newest frame with the VR arm view headless, or
// publish it to the operator window's frame exchange).
//
// The stages are the same in both threading modes; who runs them differs:
//   multi   video-rx thread: onDatagram() (Asio on its own io_context); decode thread:
//           decodeLoop(), asleep on a doorbell while there is nothing to decode; render thread:
//           renderTick() periodically at video.render_hz.
//   single  the master's one thread: onDatagram() from its io_context poll, decodeStep() with
//           the time slice after each haptic tick, renderTick() when a render is due.
// Stages hand over through SPSC rings of indexes into fixed sets of buffers (JPEG slots, the
// decoded FramePool), so nothing is allocated per frame after start and no stage waits for
// another: a frame that finds no free buffer is dropped and counted.
//
// Frames arrive stamped with the slave's capture time; video latency is measured from capture
// (translated to the master's clock with the clock-sync offset) to the moment the frame was
// first composed.
#pragma once

#include <asio/io_context.hpp>
#include <atomic>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>
#include "tele/net/timer.hpp"

#include "compositor.hpp"
#include "tele/config/profile.hpp"
#include "tele/core/histogram.hpp"
#include "tele/net/clock_sync.hpp"
#include "tele/net/frame_reassembly.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/threads/doorbell.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/spsc_ring.hpp"
#include "tele/video/frame_exchange.hpp"
#include "tele/video/frame_pool.hpp"
#include "tele/video/sliced_jpeg_decoder.hpp"

namespace tele::detail {

class MasterVideo {
 public:
  // `clock` (written by the master's receive thread) and `arm_pose` (the VR arm's displayed hand
  // pose, written by the render stage just before renderTick()) must outlive this. Allocates
  // every buffer.
  MasterVideo(const Profile& p, const Mailbox<net::ClockEstimate>& clock,
              const Mailbox<Pose>& arm_pose);
  ~MasterVideo();

  // Binds the video socket on `io` and starts receiving and sending hellos to `peer` (the link's
  // video port, or the slave's), secured by `session` unless it is null. Throws
  // tele::NetworkError. Not real-time.
  void open(asio::io_context& io, const net::PeerAddress& peer, net::SecureSession* session);
  // Closes the socket (after the thread running `io` has stopped).
  void close();
  [[nodiscard]] uint16_t localPort() const;

  // Decode stage, single mode: starts the next queued frame when idle and decodes until
  // deadline_ns (INT64_MAX: the whole frame). True while a frame is still being decoded.
  bool decodeStep(int64_t deadline_ns) noexcept;
  // Decode stage, multi mode: loops until stopDecodeLoop() (returns at once if that came first),
  // sleeping on the doorbell when idle; with a time slice, yields the CPU after each slice.
  void decodeLoop(int time_slice_us) noexcept;
  // Wakes and ends decodeLoop().
  void stopDecodeLoop() noexcept;

  // Before the stages start: the render stage publishes each new frame to `display` (the
  // operator window takes it from there) instead of composing it headless. Null: headless.
  void setDisplay(video::FrameExchange* display) noexcept { display_ = display; }

  // Render stage: takes the newest decoded frame and composes it with the VR view, or publishes
  // it to the display. Real-time safe.
  void renderTick() noexcept;

  // Counters for status lines; any thread.
  [[nodiscard]] uint64_t framesDecoded() const noexcept { return frames_decoded_.load(); }
  [[nodiscard]] uint64_t framesComposed() const noexcept { return frames_composed_.load(); }
  [[nodiscard]] const Histogram& latencyNs() const noexcept { return latency_ns_; }
  [[nodiscard]] const Compositor& compositor() const noexcept { return compositor_; }
  // Every video metric. Any thread (atomics, histograms, the reassembler's published counts).
  [[nodiscard]] nlohmann::json metrics() const;
  // Frames that reached the master but were never composed, all reasons.
  [[nodiscard]] uint64_t framesDropped() const;
  // The reassembler's counts as of its latest fragment. Any thread.
  [[nodiscard]] net::ReassemblyCounters reassemblyCounters() const noexcept;
  [[nodiscard]] double jpegBytesMean() const noexcept;

 private:
  struct JpegSlot {
    std::vector<uint8_t> bytes;  // capacity allocated once
    size_t size = 0;
    uint32_t frame_id = 0;
    int64_t capture_ns = 0;  // slave clock
  };

  void onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from, int64_t t_ns);
  void onFrame(const net::CompletedFrame& f) noexcept;
  void sendHello();
  bool startNext() noexcept;
  void finishDecode(bool ok) noexcept;

  const Profile& p_;
  const Mailbox<net::ClockEstimate>& clock_;
  const Mailbox<Pose>& arm_pose_;
  int64_t frame_timeout_ns_;

  // Receive stage.
  std::unique_ptr<net::UdpChannel> channel_;
  std::unique_ptr<net::Timer> hello_timer_;
  net::PeerAddress peer_;
  net::FrameReassembler reasm_;
  Mailbox<net::ReassemblyCounters> reasm_counters_;  // reasm_'s counts, for any thread
  net::RejectCounters rejects_;
  uint32_t hello_seq_ = 0;
  std::atomic<uint64_t> unexpected_peer_{0};
  std::atomic<uint64_t> wrong_type_{0};
  std::atomic<uint64_t> no_slot_{0};
  std::atomic<uint64_t> jpeg_bytes_sum_{0};
  std::atomic<uint64_t> frames_received_{0};

  // JPEG slots: free (decoder -> receiver) and queued (receiver -> decoder).
  std::vector<JpegSlot> slots_;
  SpscRing<int> free_slots_;
  SpscRing<int> queued_slots_;
  Doorbell bell_;
  std::atomic<bool> decode_running_{true};  // until stopDecodeLoop(), even before decodeLoop()

  // Decode stage.
  video::SlicedJpegDecoder decoder_;
  video::FramePool pool_;
  int decoding_slot_ = -1;
  int decoding_frame_ = video::FramePool::kNoFrame;
  int64_t decode_start_ns_ = 0;
  int64_t decode_cpu_ns_ = 0;  // this thread's CPU time on the frame so far
  Histogram decode_ns_;        // CPU time per frame: the decoding work itself
  Histogram decode_wall_ns_;   // first to last slice, preemptions and slices between included
  std::atomic<uint64_t> frames_decoded_{0};
  std::atomic<uint64_t> decode_failed_{0};
  std::atomic<uint64_t> superseded_queued_{0};
  std::atomic<uint64_t> no_frame_{0};
  std::atomic<uint64_t> decode_slices_{0};

  // Decoded frames: decoder -> render.
  SpscRing<int> decoded_;

  // Render stage.
  video::FrameExchange* display_ = nullptr;
  Compositor compositor_;
  ArmKinematics kin_;
  JointVector q_view_;
  int shown_ = video::FramePool::kNoFrame;
  Histogram latency_ns_;
  std::atomic<uint64_t> frames_composed_{0};
  std::atomic<uint64_t> superseded_decoded_{0};
  std::atomic<uint64_t> composed_unsynced_{0};
  std::atomic<uint64_t> renders_{0};
};

}  // namespace tele::detail
