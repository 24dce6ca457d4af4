// tele_fuzz_seeds: writes the fuzz targets' seed corpora and dictionaries (tests/fuzz/corpus/,
// tests/fuzz/dict/) from the real encoder, fragmenter and profiles, or checks that the committed
// ones are still what they make.
//
//   tele_fuzz_seeds tests/fuzz            # rewrite corpus/<target>/* and dict/*.dict
//   tele_fuzz_seeds --check tests/fuzz    # exit 1 if any differs, is missing or is extra (those
//                                         # made from the profiles need only exist)
//
// Each seed is small and valid (or a deliberate near miss), so the fuzzer starts from inputs that
// reach deep into the code under test. Regression inputs (tests/fuzz/regressions/) are not made
// here: they are the crashing inputs the fuzzer found, kept as they were.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <map>
#include <numbers>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/core/types.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/video_fragmenter.hpp"
#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;
namespace fs = std::filesystem;

namespace {

using Bytes = std::vector<uint8_t>;
// Relative path under the tests/fuzz directory -> contents.
using Files = std::map<std::string, Bytes>;
// Files copied from sources that change on their own (the shipped profiles, the schema): --check
// asks only that they exist, so that editing a profile or adding a key does not fail it.
std::set<std::string> g_copied;

Bytes bytesOf(const std::string& s) {
  return Bytes(s.begin(), s.end());
}

Bytes encoded(const Payload& p, uint32_t seq = 7, int64_t sender_ns = 1'000'000'000) {
  std::vector<uint8_t> buf(kMaxDatagram);
  const size_t n = encode(Header{typeOf(p), seq, sender_ns}, p, buf);
  buf.resize(n);
  return buf;
}

Pose samplePose() {
  Pose X;
  X.p = Vec3(0.4, -0.1, 0.3);
  X.q = Quat(Eigen::AngleAxisd(0.5, Vec3(0.0, 0.6, 0.8)));
  return X;
}

// One valid datagram of every message type (and of every camera op and motion event).
void wireSeeds(Files& out) {
  const std::string dir = "corpus/wire_decode/";
  CommandMsg c;
  c.X_base_hand = samplePose();
  c.buttons = kButtonClutch;
  out[dir + "command"] = encoded(c);
  c.flags = kCommandReportResult;
  c.buttons = kButtonGripper;
  out[dir + "command_report"] = encoded(c);

  FtSampleMsg f;
  f.sample_index = 123456;
  f.sensed_ns = 987'654'321;
  f.w_sensor.force_N = Vec3(0.5, -1.5, 3.25);
  f.w_sensor.torque_Nm = Vec3(0.01, 0.02, -0.03);
  f.R_base_sensor = samplePose().q;
  f.contact = true;
  out[dir + "ft_sample"] = encoded(f);

  HeartbeatMsg hb;
  hb.role = Role::kSlave;
  hb.last_seq_received = 42;
  hb.X_base_hand = samplePose();
  out[dir + "heartbeat_slave"] = encoded(hb);
  hb.role = Role::kMaster;
  out[dir + "heartbeat_master"] = encoded(hb);

  out[dir + "clock_ping"] = encoded(ClockPingMsg{9, 1'000});
  out[dir + "clock_pong"] = encoded(ClockPongMsg{9, 1'000, 2'000, 2'500});

  const Bytes frame = [] {
    Bytes b(3000);
    for (size_t i = 0; i < b.size(); ++i) b[i] = static_cast<uint8_t>(i * 37 + 11);
    return b;
  }();
  const VideoFragmenter full(frame, {17, 5'000'000, 640, 480, 90});
  out[dir + "video_fragment_first"] = encoded(full.fragment(0));
  out[dir + "video_fragment_last"] = encoded(full.fragment(full.fragmentCount() - 1));
  const VideoFragmenter one{std::span<const uint8_t>(frame).first(100),
                            {18, 6'000'000, 320, 240, 75}};
  out[dir + "video_fragment_single"] = encoded(one.fragment(0));

  CameraControlMsg zoom;
  zoom.op = CameraOp::kZoomSteps;
  zoom.zoom_steps = -3;
  zoom.control_id = 1;
  out[dir + "camera_zoom_steps"] = encoded(zoom);
  CameraControlMsg steps;
  steps.op = CameraOp::kPanTiltSteps;
  steps.pan_steps = 10;
  steps.tilt_steps = -20;
  steps.control_id = 2;
  out[dir + "camera_pan_tilt_steps"] = encoded(steps);
  CameraControlMsg pan_tilt;
  pan_tilt.op = CameraOp::kSetPanTilt;
  pan_tilt.pan_rad = 0.5;
  pan_tilt.tilt_rad = -0.25;
  pan_tilt.control_id = 3;
  out[dir + "camera_set_pan_tilt"] = encoded(pan_tilt);
  CameraControlMsg follow;
  follow.op = CameraOp::kFollowHand;
  follow.on = true;
  follow.control_id = 4;
  out[dir + "camera_follow_hand"] = encoded(follow);
  CameraControlMsg set_zoom;
  set_zoom.op = CameraOp::kSetZoom;
  set_zoom.hfov_rad = 1.0;
  set_zoom.control_id = 5;
  out[dir + "camera_set_zoom"] = encoded(set_zoom);

  CameraStateMsg cs;
  cs.pan_rad = -0.75;
  cs.tilt_rad = 0.25;
  cs.hfov_rad = std::numbers::pi / 3;
  cs.follow_hand = true;
  cs.last_control_id = 5;
  cs.width = 1280;
  cs.height = 720;
  cs.fps = 30.0f;
  cs.quality = 90;
  cs.frames_sent = 1000;
  out[dir + "camera_state"] = encoded(cs);

  MotionReportMsg mr;
  mr.event = MotionEvent::kCompleted;
  mr.motion_id = 3;
  mr.command_seq = 100;
  mr.replans = 2;
  mr.command_sent_ns = 1'000;
  mr.command_received_ns = 6'000'000;
  mr.motion_start_ns = 6'100'000;
  mr.segment_start_ns = 7'000'000;
  mr.event_ns = 900'000'000;
  mr.X_start = samplePose();
  mr.X_final = samplePose();
  mr.X_final.p.x() += 0.05;
  mr.p_segment_start = Vec3(0.42, -0.1, 0.3);
  mr.L_mm = 30.0;
  out[dir + "motion_report"] = encoded(mr);
  mr.event = MotionEvent::kRefused;
  out[dir + "motion_report_refused"] = encoded(mr);

  ArmStateMsg as;
  as.sampled_ns = 1'234'567'890;
  as.X_base_hand = samplePose();
  as.q << 0.1, -0.5, 1.0, 0.0, 0.7, -1.2;
  as.motion_id = 3;
  as.moving = true;
  out[dir + "arm_state"] = encoded(as);

  out[dir + "estop_engage"] = encoded(EStopMsg{EStopAction::kEngage, 77});
  out[dir + "estop_clear"] = encoded(EStopMsg{EStopAction::kClear, 78});
  SafetyStateMsg ss;
  ss.estop_engaged = true;
  ss.last_stop = SafetyStop::kContact;
  ss.last_estop_id = 77;
  ss.stops = 4;
  ss.refused = 12;
  out[dir + "safety_state"] = encoded(ss);
  out[dir + "energy"] = encoded(EnergyMsg{3, false, 0.012, 0.004, 1'234'567'890});
  ModelUpdateMsg mu;
  mu.estimate_seq = 12;
  mu.episodes = 1;
  mu.in_contact = true;
  mu.touched = true;
  mu.point = Vec3(0.4, 0.12, 0.0101);
  mu.stiffness_N_per_m = 2667.0;
  mu.damping_Ns_per_m = 30.0;
  mu.confidence = 0.9;
  mu.force_N = 0.5;
  mu.sensed_ns = 1'234'567'890;
  out[dir + "model_update"] = encoded(mu);
}

// A frame_reassembly input (see frame_reassembly.cpp for the layout).
class Stream {
 public:
  // slots 1..8, max frame bytes 1..16384, timeout 1..256 ms.
  Stream(unsigned slots, unsigned max_frame_bytes, unsigned timeout_ms) {
    b_.push_back(static_cast<uint8_t>(slots - 1));
    b_.push_back(static_cast<uint8_t>((max_frame_bytes - 1) & 0xFF));
    b_.push_back(static_cast<uint8_t>((max_frame_bytes - 1) >> 8));
    b_.push_back(static_cast<uint8_t>(timeout_ms - 1));
  }
  // Fragment i of `frag`, decoded (raw: fields taken as they are), after dt_ms (0..31).
  Stream& add(const VideoFragmenter& frag, size_t i, unsigned dt_ms = 1, bool raw = false) {
    return datagram(encoded(frag.fragment(i)), dt_ms, raw);
  }
  Stream& addFragment(const VideoFragmentMsg& m, unsigned dt_ms = 1, bool raw = true) {
    return datagram(encoded(m), dt_ms, raw);
  }
  Stream& release(unsigned dt_ms = 0) { return op(2, dt_ms); }
  Stream& expire(unsigned dt_ms = 0) { return op(3, dt_ms); }
  Stream& reset(unsigned dt_ms = 0) { return op(3 | 4, dt_ms); }
  [[nodiscard]] const Bytes& bytes() const { return b_; }

 private:
  Stream& op(unsigned code, unsigned dt_ms) {
    b_.push_back(static_cast<uint8_t>(code | (dt_ms << 3)));
    return *this;
  }
  Stream& datagram(const Bytes& d, unsigned dt_ms, bool raw) {
    op(raw ? 1 : 0, dt_ms);
    b_.push_back(static_cast<uint8_t>(d.size() & 0xFF));
    b_.push_back(static_cast<uint8_t>(d.size() >> 8));
    b_.insert(b_.end(), d.begin(), d.end());
    return *this;
  }
  Bytes b_;
};

// Small frames in 16-byte fragments (a 40-byte frame is 3 of them), and one at full MTU.
void reassemblySeeds(Files& out) {
  const std::string dir = "corpus/frame_reassembly/";
  constexpr size_t kSmallDatagram = kHeaderSize + kVideoFragmentFixedSize + 16;
  std::vector<Bytes> frames;
  for (uint8_t k = 0; k < 6; ++k) {
    Bytes b(40 + 8 * k);
    for (size_t i = 0; i < b.size(); ++i) b[i] = static_cast<uint8_t>(k * 50 + i);
    frames.push_back(std::move(b));
  }
  auto small = [&](uint32_t id, size_t k) {
    return VideoFragmenter(frames[k], {id, int64_t{id} * 33'000'000, 64, 48, 80}, kSmallDatagram);
  };

  {
    const auto f1 = small(1, 0), f2 = small(2, 1);
    Stream s(4, 4096, 100);
    for (size_t i = 0; i < f1.fragmentCount(); ++i) s.add(f1, i);
    for (size_t i = 0; i < f2.fragmentCount(); ++i) s.add(f2, i);
    out[dir + "in_order"] = s.bytes();
  }
  {
    const auto f = small(5, 2);
    Stream s(4, 4096, 100);
    s.add(f, 2).add(f, 0).add(f, 0).add(f, 3).add(f, 1).add(f, 1).release();
    out[dir + "reordered_duplicated"] = s.bytes();
  }
  {
    // Frame 10 loses fragment 1; frame 11 completes and supersedes it; 10's last one is late.
    const auto f10 = small(10, 0), f11 = small(11, 1);
    Stream s(4, 4096, 100);
    s.add(f10, 0).add(f11, 0).add(f10, 2).add(f11, 1).add(f11, 2).add(f10, 1);
    out[dir + "loss_superseded"] = s.bytes();
  }
  {
    // One slot, two frames interleaved: the first is evicted.
    const auto a = small(20, 0), b = small(21, 3);
    Stream s(1, 4096, 100);
    s.add(a, 0).add(b, 0).add(a, 1).add(b, 1).add(b, 2).add(b, 3);
    out[dir + "eviction"] = s.bytes();
  }
  {
    // A 10 ms timeout: the frame expires on expire(), its late fragment is then counted.
    const auto f = small(30, 4);
    Stream s(2, 4096, 10);
    s.add(f, 0).add(f, 1).expire(20).add(f, 2, 5).add(f, 3);
    out[dir + "expiry"] = s.bytes();
  }
  {
    // Fragments that contradict their frame, taken raw (the decoder would refuse some).
    const auto f = small(40, 1);
    VideoFragmentMsg bad = f.fragment(1);
    bad.frame_bytes += 1;
    VideoFragmentMsg gap = f.fragment(2);
    gap.offset += 1;
    VideoFragmentMsg zero = f.fragment(0);
    zero.fragment_count = 0;
    Stream s(4, 4096, 100);
    s.add(f, 0).addFragment(bad).addFragment(gap).addFragment(zero).add(f, 1, 1, true);
    s.add(f, 2, 1, true);
    out[dir + "inconsistent_raw"] = s.bytes();
  }
  {
    // A one-fragment frame, an empty frame, and a frame over the configured size.
    const Bytes empty;
    const VideoFragmenter one{std::span<const uint8_t>(frames[0]).first(12), {50, 0, 64, 48, 80}};
    const VideoFragmenter none(empty, {51, 0, 64, 48, 80});
    const VideoFragmenter big(frames[5], {52, 0, 64, 48, 80}, kSmallDatagram);
    Stream s(2, 64, 100);
    s.add(one, 0).add(none, 0).add(big, 0).add(big, 1);
    out[dir + "single_empty_too_large"] = s.bytes();
  }
  {
    // Frame ids wrapping around 2^32, then a sender restarting its numbering from 5.
    Stream s(4, 4096, 100);
    for (const uint32_t id : {0xFFFFFFFEu, 0xFFFFFFFFu, 0u, 1u, 5000u, 5u}) {
      const auto f = small(id, id % 6);
      for (size_t i = 0; i < f.fragmentCount(); ++i) s.add(f, i);
    }
    out[dir + "id_wrap_restart"] = s.bytes();
  }
  {
    // A 3000-byte frame in full-size datagrams, reset halfway through a second one.
    Bytes big(3000);
    for (size_t i = 0; i < big.size(); ++i) big[i] = static_cast<uint8_t>(i ^ (i >> 8));
    const VideoFragmenter a(big, {60, 0, 1280, 720, 90}), b(big, {61, 0, 1280, 720, 90});
    Stream s(2, 16384, 200);
    for (size_t i = 0; i < a.fragmentCount(); ++i) s.add(a, i);
    s.add(b, 0).reset().add(b, 1).add(b, 0).add(b, 2);
    out[dir + "full_mtu_reset"] = s.bytes();
  }
}

// The shipped profiles, and a few with --set overrides (after NUL bytes, see profile.cpp).
void profileSeeds(Files& out) {
  const std::string dir = "corpus/profile/";
  for (const std::string& name : builtinProfileNames()) {
    out[dir + name + ".toml"] = bytesOf(*builtinProfileText(name));
    g_copied.insert(dir + name + ".toml");
  }
  using namespace std::string_literals;
  g_copied.insert(dir + "default_with_overrides");
  out[dir + "default_with_overrides"] = bytesOf(
      *builtinProfileText("default") +
      "\0link.delay_ms=20\0log.level=debug\0threading.cpus=0-1\0master.device_rpy_deg=[0, 90, 0]"s
      "\0sweep.grid=[\"link.delay_ms=0,10\"]\0video.quality=\"75\"\0link.to_master.loss=0.25"s);
  out[dir + "directions"] = bytesOf(
      "[link]\ndelay_ms = 3\njitter_ms = 0.2\n[link.to_master]\nloss = 0.1\nreorder = 0.05\n"
      "[link.to_slave]\nbandwidth_mbps = 8.5\n");
  out[dir + "overrides_only"] =
      bytesOf("\0video.width=640\0video.height=480\0video.fps=29.97\0net.heartbeat_ms=5"s);
  out[dir + "bad_value"] = bytesOf("[video]\nwidth = 641\n[sync]\nmode = \"sideways\"\n");
  out[dir + "bad_syntax"] = bytesOf("[master\nhaptic_rate_hz = = 1000\n");
  out[dir + "strings"] = bytesOf(
      "[profile]\nname = \"t\\u00e9st\"\ndescription = '''multi\nline'''\n"
      "[slave.threading]\ncpus = \"1,3\"\nmode = \"single\"\n");
}

// A secure_session input (see secure_session.cpp for the layout). Side 0 is the master
// (initiator), 1 the slave (responder); a queue holds the datagrams sent to its side.
class Script {
 public:
  static constexpr uint8_t kMaster = 0, kSlave = 1;
  Script& hello(unsigned dt_ms = 1) { return op(0, dt_ms); }
  Script& seal(uint8_t from, const Bytes& plain, unsigned dt_ms = 1) {
    op(1, dt_ms);
    b_.push_back(from);
    b_.push_back(static_cast<uint8_t>(plain.size()));
    b_.insert(b_.end(), plain.begin(), plain.end());
    return *this;
  }
  Script& open(uint8_t side, uint16_t index, unsigned dt_ms = 1) {
    return queued(2, side, index, dt_ms);
  }
  Script& corrupt(uint8_t side, uint16_t index, uint16_t at, uint8_t x = 0x80) {
    queued(3, side, index, 1);
    u16(at);
    b_.push_back(x);
    return *this;
  }
  Script& cut(uint8_t side, uint16_t index, uint16_t length) {
    queued(4, side, index, 1);
    u16(length);
    return *this;
  }
  Script& foreign(uint8_t side, const Bytes& d) {
    op(5, 1);
    b_.push_back(side);
    u16(static_cast<uint16_t>(d.size()));
    b_.insert(b_.end(), d.begin(), d.end());
    return *this;
  }
  Script& drop(uint8_t side) {
    op(6, 0);
    b_.push_back(side);
    return *this;
  }
  Script& wait(unsigned ms) {
    for (; ms > 31; ms -= 31) op(7, 31);
    return op(7, ms);
  }
  // The handshake and one datagram each way: queues then hold master [Reply, data],
  // slave [Hello, data].
  Script& establish() {
    hello().open(kSlave, 0).open(kMaster, 0);
    seal(kMaster, bytesOf("command 1")).open(kSlave, 1);
    return seal(kSlave, bytesOf("ft sample 1")).open(kMaster, 1);
  }
  [[nodiscard]] const Bytes& bytes() const { return b_; }

 private:
  Script& op(unsigned code, unsigned dt_ms) {
    b_.push_back(static_cast<uint8_t>(code | (dt_ms << 3)));
    return *this;
  }
  Script& queued(unsigned code, uint8_t side, uint16_t index, unsigned dt_ms) {
    op(code, dt_ms);
    b_.push_back(side);
    u16(index);
    return *this;
  }
  void u16(uint16_t v) {
    b_.push_back(static_cast<uint8_t>(v & 0xFF));
    b_.push_back(static_cast<uint8_t>(v >> 8));
  }
  Bytes b_;
};

void secureSeeds(Files& out) {
  const std::string dir = "corpus/secure_session/";
  constexpr uint8_t M = Script::kMaster, S = Script::kSlave;
  CommandMsg c;
  c.X_base_hand = samplePose();
  const Bytes command = encoded(c);
  out[dir + "handshake_data"] = Script().establish().bytes();
  {
    // Replays: the data again, the Hello and the Reply again.
    Script s;
    s.establish().open(S, 1).open(M, 1).open(S, 0).open(M, 0);
    out[dir + "replays"] = s.bytes();
  }
  {
    // One byte corrupted in the outer header, session id, counter, ciphertext and tag of a
    // datagram not opened yet (which then opens), and of one already opened; a corrupted Hello
    // and Reply.
    Script s;
    s.establish().seal(M, bytesOf("command 2"));
    for (const uint16_t at : std::initializer_list<uint16_t>{0, 4, 6, 9, 17, 30, 45}) {
      s.corrupt(S, 2, at);
    }
    s.open(S, 2).corrupt(S, 1, 30);
    s.corrupt(S, 0, 20).corrupt(S, 0, 100).corrupt(M, 0, 50).corrupt(M, 0, 130);
    out[dir + "corrupted"] = s.bytes();
  }
  {
    // Cut short, to nothing, to the header, one byte past the end.
    Script s;
    s.establish().cut(S, 1, 0).cut(S, 1, 7).cut(S, 1, 24).cut(S, 1, 39).cut(S, 1, 50);
    s.cut(S, 0, 135).cut(M, 0, 137);
    out[dir + "cut"] = s.bytes();
  }
  {
    // Foreign datagrams: a plaintext tele command, secure magic with junk, a Hello-sized one.
    Script s;
    Bytes junk = bytesOf("TELS");
    junk.resize(60, 0x5A);
    Bytes hello_like = bytesOf("TELS");
    hello_like.push_back(1);
    hello_like.resize(kHandshakeSize, 0);
    s.foreign(S, command).foreign(S, junk).foreign(S, hello_like).establish();
    s.foreign(M, command).foreign(S, hello_like);
    out[dir + "foreign"] = s.bytes();
  }
  {
    // Out of order within the window, then a rekey after a silence: the new session's datagrams
    // open, and so does one of the old session still in flight.
    Script s;
    s.establish();
    for (int i = 2; i <= 7; ++i) s.seal(M, bytesOf("command " + std::to_string(i)));
    s.open(S, 4).open(S, 2).open(S, 3).open(S, 6).open(S, 5).drop(M);
    s.wait(150).hello().open(S, 8).open(M, 0).seal(M, command).open(S, 9).open(S, 7).open(S, 2);
    out[dir + "reorder_rekey"] = s.bytes();
  }
  {
    // More datagrams than the replay window: the first one is then too old.
    Script s;
    s.establish();
    for (int i = 0; i < 1100; ++i) s.seal(M, {}, 0);
    s.open(S, 1101).open(S, 300).open(S, 2).open(S, 1101);
    out[dir + "replay_window"] = s.bytes();
  }
}

// libFuzzer dictionary entry: name="bytes", with quotes, backslashes and non-printables escaped.
std::string dictEntry(const std::string& name, const std::string& value) {
  std::string s = name + "=\"";
  for (const char ch : value) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\' || c < 0x20 || c >= 0x7f) {
      char esc[5];
      std::snprintf(esc, sizeof esc, "\\x%02X", c);
      s += esc;
    } else {
      s += ch;
    }
  }
  return s + "\"\n";
}

void dictionaries(Files& out) {
  // Wire: the magic and version, and the type bytes after them.
  std::string wire = "# Made by tele_fuzz_seeds (tests/fuzz/make_seeds.cpp).\n";
  wire += dictEntry("magic", "TELE\x01");
  for (const MsgType t : {MsgType::kCommand, MsgType::kFtSample, MsgType::kHeartbeat,
                          MsgType::kClockPing, MsgType::kClockPong, MsgType::kEStop,
                          MsgType::kSafetyState, MsgType::kVideoFragment, MsgType::kCameraControl,
                          MsgType::kCameraState, MsgType::kMotionReport, MsgType::kArmState}) {
    wire += dictEntry("type_" + std::to_string(static_cast<int>(t)),
                      std::string("TELE\x01", 5) + static_cast<char>(t));
  }
  out["dict/wire_decode.dict"] = bytesOf(wire);

  // Profile: every section header and key of the schema (read from a dump of the defaults).
  std::set<std::string> words = {"true", "false", "inf", "nan", "=", "[", "]", "\"", "'''"};
  std::string section;
  const std::string dump = dumpProfile(Profile{});
  size_t pos = 0;
  while (pos < dump.size()) {
    size_t nl = dump.find('\n', pos);
    if (nl == std::string::npos) nl = dump.size();
    const std::string line = dump.substr(pos, nl - pos);
    pos = nl + 1;
    if (line.empty()) continue;
    if (line.front() == '[') {
      words.insert(line);
      section = line.substr(1, line.size() - 2);
      continue;
    }
    const std::string key = line.substr(0, line.find(' '));
    words.insert(key);
    words.insert(section + "." + key + "=");
  }
  std::string profile = "# Made by tele_fuzz_seeds (tests/fuzz/make_seeds.cpp).\n";
  size_t n = 0;
  for (const std::string& w : words) profile += dictEntry("w" + std::to_string(n++), w);
  out["dict/profile.dict"] = bytesOf(profile);
  g_copied.insert("dict/profile.dict");  // follows the schema; a stale one only lacks new keys
}

Bytes readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace

int main(int argc, char** argv) {
  const bool check = argc == 3 && std::string(argv[1]) == "--check";
  if (argc != 2 && !check) {
    std::fprintf(stderr, "usage: %s [--check] TESTS_FUZZ_DIR\n", argv[0]);
    return 2;
  }
  const fs::path root = argv[argc - 1];
  Files files;
  wireSeeds(files);
  reassemblySeeds(files);
  profileSeeds(files);
  secureSeeds(files);
  dictionaries(files);

  // The directories this program owns: every file in them is one it makes.
  std::set<fs::path> dirs;
  for (const auto& [rel, _] : files) dirs.insert((root / rel).parent_path());
  std::set<fs::path> extra;
  for (const fs::path& d : dirs) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(d, ec)) {
      const std::string rel = fs::relative(e.path(), root).generic_string();
      if (e.is_regular_file() && !files.count(rel)) extra.insert(e.path());
    }
  }

  int differences = 0;
  for (const auto& [rel, bytes] : files) {
    const fs::path p = root / rel;
    if (fs::exists(p) && (readFile(p) == bytes || (check && g_copied.count(rel)))) continue;
    if (check) {
      std::fprintf(stderr, "%s: %s\n", p.c_str(), fs::exists(p) ? "differs" : "missing");
      ++differences;
    } else {
      fs::create_directories(p.parent_path());
      std::ofstream(p, std::ios::binary)
          .write(reinterpret_cast<const char*>(bytes.data()),
                 static_cast<std::streamsize>(bytes.size()));
    }
  }
  for (const fs::path& p : extra) {
    if (check) {
      std::fprintf(stderr, "%s: not made by tele_fuzz_seeds\n", p.c_str());
      ++differences;
    } else {
      fs::remove(p);
    }
  }
  if (check && differences > 0) {
    std::fprintf(stderr,
                 "%d seed file(s) out of date: run tele_fuzz_seeds %s and commit the result\n",
                 differences, root.c_str());
    return 1;
  }
  std::printf("%zu seed and dictionary files %s\n", files.size(), check ? "up to date" : "written");
  return 0;
}
