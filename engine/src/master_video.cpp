#include "master_video.hpp"

#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cmath>

#include "side_common.hpp"
#include "tele/core/clock.hpp"
#include "tele/core/error.hpp"
#include "tele/core/metrics_json.hpp"
#include "tele/net/wire.hpp"

namespace tele::detail {

namespace {

// Largest JPEG we take for the configured image: the raw RGB size plus headers covers any
// quality (JPEG of camera images never exceeds raw), within the protocol's limit.
size_t maxJpegBytes(const Profile& p) {
  const size_t raw = static_cast<size_t>(p.video.width) * static_cast<size_t>(p.video.height) * 3;
  return std::min<size_t>(raw + 65536, net::kMaxFrameBytes);
}

int64_t threadCpuNs() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

constexpr int kJpegSlots = 4;
constexpr int kDecodedFrames = 4;

}  // namespace

MasterVideo::MasterVideo(const Profile& p, const Mailbox<net::ClockEstimate>& clock,
                         const Mailbox<Pose>& arm_pose)
    : p_(p),
      clock_(clock),
      arm_pose_(arm_pose),
      frame_timeout_ns_(msToNs(p.video.frame_timeout_ms)),
      reasm_(static_cast<size_t>(p.video.reassembly_slots), maxJpegBytes(p), frame_timeout_ns_),
      slots_(kJpegSlots),
      free_slots_(kJpegSlots + 1),
      queued_slots_(kJpegSlots + 1),
      pool_(kDecodedFrames, p.video.width, p.video.height),
      decoded_(kDecodedFrames + 1),
      compositor_(p.video.width, p.video.height, ArmGeometry{}, WorkCell::standard()),
      kin_(ArmGeometry{}),
      q_view_(ArmGeometry{}.q_home) {
  for (int i = 0; i < kJpegSlots; ++i) {
    slots_[static_cast<size_t>(i)].bytes.resize(maxJpegBytes(p));
    (void)free_slots_.tryPush(i);
  }
}

MasterVideo::~MasterVideo() = default;

void MasterVideo::open(asio::io_context& io, const net::PeerAddress& peer,
                       net::SecureSession* session) {
  peer_ = peer;
  channel_ = std::make_unique<net::UdpChannel>(io, p_.net.master_host, p_.net.master_video_port,
                                               "master video");
  if (session) channel_->secure(*session, peer);
  channel_->startReceiving([this](std::span<const uint8_t> d, const net::PeerAddress& from,
                                  int64_t t) { onDatagram(d, from, t); });
  hello_timer_ = std::make_unique<net::Timer>(io);
  sendHello();
}

void MasterVideo::close() {
  if (hello_timer_) hello_timer_->cancel();
  if (channel_) channel_->close();
}

uint16_t MasterVideo::localPort() const {
  return channel_ ? channel_->localPort() : 0;
}

// The master's heartbeats on the video socket tell the link (and the slave) where video goes.
void MasterVideo::sendHello() {
  std::array<uint8_t, net::kMaxDatagram> buf;
  const net::HeartbeatMsg hb{net::Role::kMaster, 0, Pose{}};
  const size_t n =
      net::encode(net::Header{net::MsgType::kHeartbeat, ++hello_seq_, nowNs()}, hb, buf);
  channel_->sendTo({buf.data(), n}, peer_);
  hello_timer_->expires_after(std::chrono::nanoseconds(msToNs(p_.net.heartbeat_ms)));
  hello_timer_->async_wait([this](asio::error_code ec) {
    if (!ec) sendHello();
  });
}

// ---- receive stage ---------------------------------------------------------------------------

void MasterVideo::onDatagram(std::span<const uint8_t> d, const net::PeerAddress& from,
                             int64_t t_ns) {
  net::Message m;
  if (!decodeFromPeer(d, from, peer_, rejects_, unexpected_peer_, m)) return;
  const auto* f = std::get_if<net::VideoFragmentMsg>(&m.payload);
  if (!f) {
    bump(wrong_type_);
    return;
  }
  if (reasm_.add(*f, t_ns) == net::FrameReassembler::Result::kCompleted) {
    onFrame(*reasm_.completed());
    reasm_.release();
  }
  reasm_counters_.write(reasm_.counters());
}

net::ReassemblyCounters MasterVideo::reassemblyCounters() const noexcept {
  net::ReassemblyCounters c;
  (void)reasm_counters_.read(c);
  return c;
}

// A complete frame is copied into a free JPEG slot and queued for the decoder; without a free
// slot the decoder is behind and the frame is dropped here.
void MasterVideo::onFrame(const net::CompletedFrame& f) noexcept {
  bump(frames_received_);
  bump(jpeg_bytes_sum_, f.bytes.size());
  int i = -1;
  if (!free_slots_.tryPop(i)) {
    bump(no_slot_);
    return;
  }
  JpegSlot& s = slots_[static_cast<size_t>(i)];
  std::copy(f.bytes.begin(), f.bytes.end(), s.bytes.begin());
  s.size = f.bytes.size();
  s.frame_id = f.frame_id;
  s.capture_ns = f.capture_ns;
  (void)queued_slots_.tryPush(i);  // never full: it holds at most every slot
  bell_.ring();
}

// ---- decode stage ----------------------------------------------------------------------------

// Takes the newest queued frame (older ones are superseded: the operator wants now, not a
// backlog) and begins decoding it into a free pool frame.
bool MasterVideo::startNext() noexcept {
  int i = -1;
  int newest = -1;
  while (queued_slots_.tryPop(i)) {
    if (newest >= 0) {
      bump(superseded_queued_);
      (void)free_slots_.tryPush(newest);
    }
    newest = i;
  }
  if (newest < 0) return false;
  const int k = pool_.acquire();
  if (k == video::FramePool::kNoFrame) {
    bump(no_frame_);
    (void)free_slots_.tryPush(newest);
    return false;
  }
  const JpegSlot& s = slots_[static_cast<size_t>(newest)];
  decode_start_ns_ = nowNs();
  decode_cpu_ns_ = 0;
  if (decoder_.begin({s.bytes.data(), s.size}, pool_.frame(k)) != video::JpegStatus::kOk) {
    bump(decode_failed_);
    pool_.release(k);
    (void)free_slots_.tryPush(newest);
    return false;
  }
  decoding_slot_ = newest;
  decoding_frame_ = k;
  return true;
}

void MasterVideo::finishDecode(bool ok) noexcept {
  const JpegSlot& s = slots_[static_cast<size_t>(decoding_slot_)];
  video::RgbFrame& frame = pool_.frame(decoding_frame_);
  if (ok) {
    decode_ns_.record(decode_cpu_ns_);
    decode_wall_ns_.record(nowNs() - decode_start_ns_);
    frame.setCaptureNs(s.capture_ns);
    frame.setSequence(s.frame_id);
    bump(frames_decoded_);
    if (!decoded_.tryPush(decoding_frame_)) pool_.release(decoding_frame_);
  } else {
    bump(decode_failed_);
    pool_.release(decoding_frame_);
  }
  (void)free_slots_.tryPush(decoding_slot_);
  decoding_slot_ = -1;
  decoding_frame_ = video::FramePool::kNoFrame;
}

bool MasterVideo::decodeStep(int64_t deadline_ns) noexcept {
  const int64_t cpu0 = threadCpuNs();
  if (decoding_slot_ < 0 && !startNext()) return false;
  const video::SliceStatus st = decoder_.step(deadline_ns);
  decode_cpu_ns_ += threadCpuNs() - cpu0;
  if (st == video::SliceStatus::kInProgress) {
    bump(decode_slices_);
    return true;
  }
  finishDecode(st == video::SliceStatus::kDone);
  return false;
}

void MasterVideo::decodeLoop(int time_slice_us) noexcept {
  const int64_t slice_ns = time_slice_us > 0 ? int64_t{time_slice_us} * 1000 : 0;
  for (;;) {
    // Ticket first, then the stop flag and the queue: a stop or a frame that comes after the
    // ticket was taken makes waitPast() return at once.
    const uint32_t ticket = bell_.ticket();
    if (!decode_running_.load(std::memory_order_relaxed)) break;
    bool more = false;
    do {
      more = decodeStep(slice_ns > 0 ? nowNs() + slice_ns : INT64_MAX);
      // Between slices, let any thread of the same priority on this CPU run.
      if (more) sched_yield();
    } while (more && decode_running_.load(std::memory_order_relaxed));
    bell_.waitPast(ticket);
  }
}

void MasterVideo::stopDecodeLoop() noexcept {
  decode_running_.store(false);
  bell_.ring();
}

// ---- render stage ----------------------------------------------------------------------------

void MasterVideo::renderTick() noexcept {
  // Newest decoded frame; older ones were never shown.
  int k = video::FramePool::kNoFrame;
  int newest = video::FramePool::kNoFrame;
  while (decoded_.tryPop(k)) {
    if (newest != video::FramePool::kNoFrame) {
      bump(superseded_decoded_);
      pool_.release(newest);
    }
    newest = k;
  }
  if (newest != video::FramePool::kNoFrame) {
    if (display_) {
      (void)display_->publishCopy(pool_.frame(newest));  // the pool's frames fit it
    } else {
      compositor_.setVideo(pool_.frame(newest));
    }
  }
  // Headless: the VR arm at the displayed hand pose (inverse kinematics, seeded with the last).
  // The window draws the arm itself.
  Pose hand;
  if (!display_ && arm_pose_.read(hand)) {
    JointVector q;
    if (kin_.inverse(hand, q_view_, q)) q_view_ = q;
    compositor_.drawArm(q_view_, hand.p);
  }
  bump(renders_);
  if (newest == video::FramePool::kNoFrame) return;

  // Capture (slave clock) to composed (master clock).
  const int64_t composed = nowNs();
  net::ClockEstimate ce;
  int64_t captured = 0;
  int64_t latency = 0;
  if (clock_.read(ce) && ce.valid) {
    // The capture time comes off the wire: no overflow whatever its value.
    if (!__builtin_sub_overflow(pool_.frame(newest).captureNs(), ce.offset_ns, &captured) &&
        !__builtin_sub_overflow(composed, captured, &latency)) {
      latency_ns_.record(latency);
    }
  } else {
    bump(composed_unsynced_);
  }
  bump(frames_composed_);
  if (shown_ != video::FramePool::kNoFrame) pool_.release(shown_);
  shown_ = newest;
}

// ---- metrics ---------------------------------------------------------------------------------

double MasterVideo::jpegBytesMean() const noexcept {
  const uint64_t n = frames_received_.load();
  return n ? static_cast<double>(jpeg_bytes_sum_.load()) / static_cast<double>(n) : 0.0;
}

uint64_t MasterVideo::framesDropped() const {
  const net::ReassemblyCounters c = reassemblyCounters();
  return c.frames_dropped + c.frames_too_large + c.frames_stale + no_slot_.load() +
         superseded_queued_.load() + no_frame_.load() + decode_failed_.load() +
         superseded_decoded_.load() + (display_ ? display_->superseded() : 0);
}

nlohmann::json MasterVideo::metrics() const {
  const net::ReassemblyCounters c = reassemblyCounters();
  const double raw = static_cast<double>(p_.video.width) * p_.video.height * 3.0;
  const double mean = jpegBytesMean();
  nlohmann::json rejected = nlohmann::json::object();
  for (size_t i = 1; i < net::kDecodeErrorCount; ++i) {
    const auto e = static_cast<net::DecodeError>(i);
    if (rejects_.get(e)) rejected[net::decodeErrorName(e)] = rejects_.get(e);
  }
  rejected["unexpected_peer"] = unexpected_peer_.load();
  rejected["wrong_type"] = wrong_type_.load();
  return {
      {"width", p_.video.width},
      {"height", p_.video.height},
      {"fps", p_.video.fps},
      {"quality", p_.video.quality},
      {"frames_received", frames_received_.load()},
      {"frames_decoded", frames_decoded_.load()},
      {"frames_composed", frames_composed_.load()},
      {"frames_dropped", framesDropped()},
      {"jpeg_bytes_mean", mean},
      {"compression_rate", mean > 0 ? 1.0 - mean / raw : 0.0},
      {"decode_ms", histogramJson(decode_ns_.snapshot(), 1e6)},
      {"decode_wall_ms", histogramJson(decode_wall_ns_.snapshot(), 1e6)},
      {"renders", renders_.load()},
      {"decode_slices", decode_slices_.load()},
      {"composed_unsynced", composed_unsynced_.load()},
      {"display",
       {{"enabled", display_ != nullptr},
        {"published", display_ ? display_->published() : 0},
        {"taken", display_ ? display_->taken() : 0},
        {"superseded", display_ ? display_->superseded() : 0}}},
      {"dropped",
       {{"reassembly_incomplete", c.frames_dropped},
        {"reassembly_evicted", c.frames_evicted},
        {"reassembly_expired", c.frames_expired},
        {"reassembly_superseded", c.frames_superseded},
        {"too_large", c.frames_too_large},
        {"reassembly_stale", c.frames_stale},
        {"no_jpeg_slot", no_slot_.load()},
        {"superseded_before_decode", superseded_queued_.load()},
        {"no_decode_frame", no_frame_.load()},
        {"decode_failed", decode_failed_.load()},
        {"superseded_before_render", superseded_decoded_.load()},
        {"superseded_before_display", display_ ? display_->superseded() : 0}}},
      {"fragments",
       {{"received", c.fragments_received},
        {"duplicate", c.fragments_duplicate},
        {"inconsistent", c.fragments_inconsistent},
        {"late", c.fragments_late}}},
      {"rejected", rejected},
  };
}

}  // namespace tele::detail
