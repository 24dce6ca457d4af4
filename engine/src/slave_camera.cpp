#include "slave_camera.hpp"

#include <cmath>

#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/net/video_fragmenter.hpp"

namespace tele::detail {

SlaveCamera::SlaveCamera(const Profile& p, Camera& camera, const SideClock& clock)
    : p_(p),
      camera_(camera),
      clock_(clock),
      frame_(p.video.width, p.video.height),
      encoder_(
          {.max_width = p.video.width, .max_height = p.video.height, .quality = p.video.quality}) {
  const CameraFormat f = camera.format();
  if (f.width != p.video.width || f.height != p.video.height) {
    throw ConfigError("camera format " + std::to_string(f.width) + "x" + std::to_string(f.height) +
                      " differs from video.width x video.height " + std::to_string(p.video.width) +
                      "x" + std::to_string(p.video.height));
  }
}

void SlaveCamera::open(asio::io_context& io, const net::PeerAddress& control_master,
                       net::SecureSession* session) {
  control_master_ = &control_master;
  channel_ = std::make_unique<net::UdpChannel>(io, p_.net.slave_host, p_.net.slave_video_port,
                                               "slave video");
  if (session) channel_->secure(*session);
  camera_.open();
  camera_.setFollowHand(p_.video.follow_hand);
  publishState();
  channel_->startReceiving([this](std::span<const uint8_t> d, const net::PeerAddress& from,
                                  int64_t t) { onDatagram(d, from, t); });
}

void SlaveCamera::close() {
  if (channel_) channel_->close();
  camera_.close();
}

uint16_t SlaveCamera::localPort() const {
  return channel_ ? channel_->localPort() : 0;
}

// Only the master's hellos arrive here, from the host of the control channel's master; the
// first such sender is pinned and another takes over only after the link timeout of silence, as
// on the control channel.
void SlaveCamera::onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from,
                             int64_t t_mono_ns) {
  net::Message m;
  const net::DecodeError e = net::decode(d, m);
  if (e != net::DecodeError::kOk) {
    rejects_.count(e);
    return;
  }
  const auto* hb = std::get_if<net::HeartbeatMsg>(&m.payload);
  if (!hb || hb->role != net::Role::kMaster || !from.sameHost(*control_master_)) {
    bump(unexpected_peer_);
    return;
  }
  if (!(from == master_)) {
    if (master_.valid() && t_mono_ns - master_heard_ns_ <= msToNs(p_.safety.link_timeout_ms)) {
      bump(unexpected_peer_);
      return;
    }
    master_ = from;
    peer_.write(from);
    bump(master_changes_);
  }
  master_heard_ns_ = t_mono_ns;
}

void SlaveCamera::pushControl(const net::CameraControlMsg& c) noexcept {
  if (!controls_.tryPush(c)) bump(controls_dropped_);
}

void SlaveCamera::apply(const net::CameraControlMsg& c) noexcept {
  switch (c.op) {
    case net::CameraOp::kZoomSteps: camera_.zoomSteps(c.zoom_steps); break;
    case net::CameraOp::kPanTiltSteps: camera_.panTiltSteps(c.pan_steps, c.tilt_steps); break;
    case net::CameraOp::kSetPanTilt: camera_.setPanTilt(c.pan_rad, c.tilt_rad); break;
    case net::CameraOp::kFollowHand: camera_.setFollowHand(c.on); break;
    case net::CameraOp::kSetZoom: camera_.setHfov(c.hfov_rad); break;
  }
  last_control_id_ = c.control_id;
  bump(controls_applied_);
}

void SlaveCamera::publishState() noexcept {
  const CameraState cs = camera_.state();
  net::CameraStateMsg s;
  s.pan_rad = cs.pan_rad;
  s.tilt_rad = cs.tilt_rad;
  s.hfov_rad = cs.hfov_rad;
  s.follow_hand = cs.follow_hand;
  s.last_control_id = last_control_id_;
  s.width = static_cast<uint16_t>(p_.video.width);
  s.height = static_cast<uint16_t>(p_.video.height);
  s.fps = static_cast<float>(p_.video.fps);
  s.quality = static_cast<uint8_t>(p_.video.quality);
  s.frames_sent = static_cast<uint32_t>(frames_sent_.load(std::memory_order_relaxed));
  state_.write(s);
}

net::CameraStateMsg SlaveCamera::state() const noexcept {
  net::CameraStateMsg s;
  (void)state_.read(s);
  return s;
}

void SlaveCamera::captureTick() noexcept {
  // The operator's controls first, so this frame shows them.
  net::CameraControlMsg c;
  while (controls_.tryPop(c)) apply(c);

  const int64_t t0 = nowNs();
  const CaptureResult r = camera_.capture(
      clock_.now(), {frame_.data(), frame_.width(), frame_.height(), frame_.stride()});
  publishState();
  if (!r.ok) return;
  bump(frames_captured_);
  const int64_t t1 = nowNs();
  const video::JpegEncodeResult enc = encoder_.encode(frame_);
  const int64_t t2 = nowNs();
  capture_ns_.record(t1 - t0);
  encode_ns_.record(t2 - t1);
  if (enc.status != video::JpegStatus::kOk) {
    bump(encode_failed_);
    return;
  }
  net::PeerAddress to;
  if (!peer_.read(to)) {
    bump(frames_unsent_no_peer_);
    return;
  }
  // Every fragment at once: the link and the master's socket buffer the burst.
  const net::VideoFragmenter frag(
      enc.bytes, {++frame_id_, r.capture_ns, static_cast<uint16_t>(frame_.width()),
                  static_cast<uint16_t>(frame_.height()), static_cast<uint8_t>(p_.video.quality)});
  if (!frag.valid()) {
    bump(frames_too_large_);
    return;
  }
  std::array<uint8_t, net::kMaxDatagram> buf;
  uint64_t failed = 0;
  for (size_t i = 0; i < frag.fragmentCount(); ++i) {
    const net::Header h{net::MsgType::kVideoFragment, ++seq_, clock_.now()};
    if (!channel_->sendTo({buf.data(), frag.encodeFragment(i, h, buf)}, to)) ++failed;
  }
  send_ns_.record(nowNs() - t2);
  bump(fragments_sent_, frag.fragmentCount() - failed);
  bump(fragments_failed_, failed);
  // A frame counts as sent when all of it left; a partly sent one is lost at the master.
  if (failed == 0) {
    bump(frames_sent_);
    bump(jpeg_bytes_sum_, enc.bytes.size());
  } else {
    bump(frames_send_failed_);
  }
}

nlohmann::json SlaveCamera::metrics() const {
  const uint64_t sent = frames_sent_.load();
  const double mean =
      sent ? static_cast<double>(jpeg_bytes_sum_.load()) / static_cast<double>(sent) : 0.0;
  const double raw = static_cast<double>(p_.video.width) * p_.video.height * 3.0;
  const net::CameraStateMsg s = state();
  net::PeerAddress peer;
  return {
      {"width", p_.video.width},
      {"height", p_.video.height},
      {"fps", p_.video.fps},
      {"quality", p_.video.quality},
      {"frames_captured", frames_captured_.load()},
      {"frames_sent", sent},
      {"frames_unsent_no_peer", frames_unsent_no_peer_.load()},
      {"encode_failed", encode_failed_.load()},
      {"frames_too_large", frames_too_large_.load()},
      {"frames_send_failed", frames_send_failed_.load()},
      {"fragments_sent", fragments_sent_.load()},
      {"fragments_failed", fragments_failed_.load()},
      {"jpeg_bytes_mean", mean},
      {"compression_rate", mean > 0 ? 1.0 - mean / raw : 0.0},
      {"capture_ms", histogramJson(capture_ns_.snapshot(), 1e6)},
      {"encode_ms", histogramJson(encode_ns_.snapshot(), 1e6)},
      {"send_ms", histogramJson(send_ns_.snapshot(), 1e6)},
      {"controls_applied", controls_applied_.load()},
      {"controls_dropped", controls_dropped_.load()},
      {"master", peer_.read(peer) ? peer.toString() : "(none)"},
      {"master_changes", master_changes_.load()},
      {"rejected_unexpected", unexpected_peer_.load()},
      {"rejected_malformed", rejects_.total()},
      {"camera",
       {{"pan_rad", s.pan_rad},
        {"tilt_rad", s.tilt_rad},
        {"hfov_rad", s.hfov_rad},
        {"follow_hand", s.follow_hand},
        {"last_control_id", s.last_control_id}}},
  };
}

}  // namespace tele::detail
