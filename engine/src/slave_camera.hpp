// The slave's video path: camera capture -> JPEG encode -> fragments on the video socket.
//
// captureTick() runs on the camera thread (multi-thread mode, a periodic thread at video.fps,
// SCHED_OTHER by default so that rendering and encoding yield to the control loop) or on the
// slave's one thread (single mode, whenever a frame is due). It applies the operator's camera
// controls queued by the receive thread, captures a frame stamped with the slave clock, encodes
// it and sends it at once as fragments under the MTU to the master's video address, which the
// video socket learns from the master's hellos (pinned like the control channel's master).
//
// Buffers (capture frame, encoder output) are allocated at construction; libjpeg-turbo
// allocates its own working memory inside every encode, which is why this never runs on the
// control loop's real-time section.
#pragma once

#include <asio/io_context.hpp>
#include <atomic>
#include <memory>
#include <nlohmann/json.hpp>

#include "side_common.hpp"
#include "tele/config/profile.hpp"
#include "tele/core/histogram.hpp"
#include "tele/drivers/camera.hpp"
#include "tele/net/udp_channel.hpp"
#include "tele/net/wire.hpp"
#include "tele/threads/mailbox.hpp"
#include "tele/threads/spsc_ring.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"

namespace tele::detail {

class SlaveCamera {
 public:
  // `camera` and `clock` must outlive this. Throws tele::Error when the camera's format differs
  // from the profile's video keys.
  SlaveCamera(const Profile& p, Camera& camera, const SideClock& clock);

  // Opens the camera and binds the video socket on `io` (the receive thread's). Video goes only
  // to a sender on the host of `control_master`, the control channel's pinned master (read on
  // the thread running `io`, which must be the one that writes it). The channel is secured by
  // `session` unless it is null. Throws.
  void open(asio::io_context& io, const net::PeerAddress& control_master,
            net::SecureSession* session);
  void close();
  [[nodiscard]] uint16_t localPort() const;

  // From the receive thread: queues an operator's camera control. Real-time safe.
  void pushControl(const net::CameraControlMsg& c) noexcept;
  // Applies queued controls, captures, encodes and sends one frame. Camera thread only.
  void captureTick() noexcept;
  // The camera's state as of the last captureTick(); any thread.
  [[nodiscard]] net::CameraStateMsg state() const noexcept;

  [[nodiscard]] nlohmann::json metrics() const;

 private:
  void onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from, int64_t t_ns);
  void apply(const net::CameraControlMsg& c) noexcept;
  void publishState() noexcept;

  const Profile& p_;
  Camera& camera_;
  const SideClock& clock_;
  std::unique_ptr<net::UdpChannel> channel_;

  // Receive side (receive thread).
  const net::PeerAddress* control_master_ = nullptr;
  net::PeerAddress master_;
  int64_t master_heard_ns_ = 0;
  net::RejectCounters rejects_;
  std::atomic<uint64_t> unexpected_peer_{0};
  std::atomic<uint64_t> master_changes_{0};
  Mailbox<net::PeerAddress> peer_;
  SpscRing<net::CameraControlMsg> controls_{64};
  std::atomic<uint64_t> controls_dropped_{0};

  // Camera thread.
  video::RgbFrame frame_;
  video::JpegEncoder encoder_;
  uint32_t frame_id_ = 0;
  uint32_t seq_ = 0;
  uint32_t last_control_id_ = 0;
  Mailbox<net::CameraStateMsg> state_;
  Histogram capture_ns_;
  Histogram encode_ns_;
  Histogram send_ns_;
  std::atomic<uint64_t> frames_captured_{0};
  std::atomic<uint64_t> frames_sent_{0};
  std::atomic<uint64_t> frames_unsent_no_peer_{0};
  std::atomic<uint64_t> encode_failed_{0};
  std::atomic<uint64_t> frames_too_large_{0};    // beyond what the protocol can fragment
  std::atomic<uint64_t> frames_send_failed_{0};  // some fragment refused by the kernel
  std::atomic<uint64_t> fragments_sent_{0};
  std::atomic<uint64_t> fragments_failed_{0};
  std::atomic<uint64_t> jpeg_bytes_sum_{0};
  std::atomic<uint64_t> controls_applied_{0};
};

}  // namespace tele::detail
