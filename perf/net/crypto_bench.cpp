// tele-crypto-bench: what the link's authenticated encryption costs on the force path and per
// video frame, against the plain path measured in the same run, iteration by iteration.
//
// FT path: the slave encodes an FT sample, the master decodes it (plain); secure adds the seal
// on the slave and the open (replay window and authentication) on the master. Video: a frame of
// --frame-kb kB cut into full fragments, each sealed and opened. Both sides of a session run in
// this one thread, so the figures are CPU cost, without the network.
//
//   tele-crypto-bench --samples 200000 --frame-kb 240 --out out/crypto-bench
#include <CLI/CLI.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <vector>

#include "tele/core/clock.hpp"
#include "tele/core/version.hpp"
#include "tele/net/secure_session.hpp"
#include "tele/net/wire.hpp"

using namespace tele;
using namespace tele::net;

namespace {

struct Stats {
  double p50, p99, p999, max;
};

Stats stats(std::vector<int64_t>& ns) {
  std::sort(ns.begin(), ns.end());
  auto at = [&](double q) {
    return static_cast<double>(ns[std::min(
               ns.size() - 1, static_cast<size_t>(q * static_cast<double>(ns.size())))]) /
           1e3;
  };
  return {at(0.50), at(0.99), at(0.999), static_cast<double>(ns.back()) / 1e3};
}

// A session both ways, as after the handshake.
struct Sessions {
  IdentityKeys m = generateIdentity(), s = generateIdentity();
  SecureSession master{SecureRole::kInitiator, m, s.public_key, 1e9};
  SecureSession slave{SecureRole::kResponder, s, m.public_key, 1e9};
  std::array<uint8_t, 2048> buf{};

  Sessions() {
    std::array<uint8_t, kHandshakeSize> hello{};
    const size_t n = master.helloIfDue(1, hello);
    const auto reply = slave.open({hello.data(), n}, 1, buf);
    std::vector<uint8_t> r(reply.bytes.begin(), reply.bytes.end());
    (void)master.open(r, 1, buf);
    std::array<uint8_t, kMaxLinkDatagram> sealed{};
    const std::array<uint8_t, 1> one{0};
    (void)slave.open({sealed.data(), master.seal(one, sealed)}, 1, buf);
    if (!master.established() || !slave.established()) throw std::runtime_error("no session");
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tele-crypto-bench: the cost of the link's authenticated encryption"};
  size_t samples = 200000;
  double frame_kb = 240.0;
  int frames = 300;
  std::string out;
  app.add_option("--samples", samples, "FT samples timed per path")
      ->check(CLI::Range(1000, 100000000));
  app.add_option("--frame-kb", frame_kb,
                 "Encoded video frame size, kB (1280x720 q90 of the sim camera: ~236)")
      ->check(CLI::Range(1.0, 16384.0));
  app.add_option("--frames", frames, "Video frames timed per path")->check(CLI::Range(10, 100000));
  app.add_option("--out", out, "Directory for results.csv (optional)");
  app.set_version_flag("--version", tele::versionLine("tele-crypto-bench"));
  CLI11_PARSE(app, argc, argv);

  Sessions ss;
  std::array<uint8_t, kMaxDatagram> plain{};
  std::array<uint8_t, kMaxLinkDatagram> sealed{};
  std::vector<int64_t> t_plain, t_secure;
  t_plain.reserve(samples);
  t_secure.reserve(samples);
  uint64_t failures = 0;
  FtSampleMsg ft;
  ft.w_sensor.force_N = Vec3(0.5, -1.25, 3.0);
  for (size_t i = 0; i < samples; ++i) {
    ft.sample_index = i;
    // Alternating, so that both paths see the same machine state.
    for (const bool secure : {false, true}) {
      Message m;
      const int64_t t0 = nowNs();
      const size_t n = encode(Header{MsgType::kFtSample, static_cast<uint32_t>(i), t0}, ft, plain);
      bool ok = false;
      if (!secure) {
        ok = decode({plain.data(), n}, m) == DecodeError::kOk;
      } else {
        const size_t k = ss.slave.seal({plain.data(), n}, sealed);
        const auto o = ss.master.open({sealed.data(), k}, t0, ss.buf);
        ok = o.kind == SecureSession::Opened::Kind::kData && decode(o.bytes, m) == DecodeError::kOk;
      }
      const int64_t dt = nowNs() - t0;
      failures += !ok;
      (secure ? t_secure : t_plain).push_back(dt);
    }
  }
  const Stats fp = stats(t_plain), fs = stats(t_secure);

  // Video: a frame's worth of full fragments, sealed on the slave, opened on the master.
  const size_t frame_bytes = static_cast<size_t>(frame_kb * 1024);
  const size_t fragments = (frame_bytes + kMaxVideoFragmentData - 1) / kMaxVideoFragmentData;
  std::vector<int64_t> t_frame;
  std::array<uint8_t, kMaxDatagram> frag{};
  for (size_t i = 0; i < frag.size(); ++i) frag[i] = static_cast<uint8_t>(i * 7);
  for (int f = 0; f < frames; ++f) {
    const int64_t t0 = nowNs();
    for (size_t k = 0; k < fragments; ++k) {
      const size_t n = ss.slave.seal(frag, sealed);
      const auto o = ss.master.open({sealed.data(), n}, t0, ss.buf);
      failures += o.kind != SecureSession::Opened::Kind::kData;
    }
    t_frame.push_back(nowNs() - t0);
  }
  const Stats vs = stats(t_frame);

  std::cout << std::fixed << std::setprecision(3) << "FT sample (" << samples
            << " each, alternating), us: plain encode+decode p50 " << fp.p50 << " p99 " << fp.p99
            << " p99.9 " << fp.p999 << " max " << fp.max << "\n"
            << "  secure encode+seal+open+decode p50 " << fs.p50 << " p99 " << fs.p99 << " p99.9 "
            << fs.p999 << " max " << fs.max << "\n"
            << "  added by the security layer: p50 +" << fs.p50 - fp.p50 << " us, p99 +"
            << fs.p99 - fp.p99 << " us (target < 20 us p99)\n"
            << "Video frame of " << frame_kb << " kB (" << fragments << " fragments of "
            << kMaxDatagram << " B), seal+open per frame, us: p50 " << vs.p50 << " p99 " << vs.p99
            << " max " << vs.max << "; " << vs.p50 / static_cast<double>(fragments)
            << " us per fragment\n"
            << "failures " << failures << "\n";
  if (!out.empty()) {
    std::filesystem::create_directories(out);
    std::ofstream csv(out + "/results.csv");
    csv << "path,count,p50_us,p99_us,p999_us,max_us\n"
        << "ft_plain," << samples << "," << fp.p50 << "," << fp.p99 << "," << fp.p999 << ","
        << fp.max << "\n"
        << "ft_secure," << samples << "," << fs.p50 << "," << fs.p99 << "," << fs.p999 << ","
        << fs.max << "\n"
        << "video_frame_" << frame_kb << "kB," << frames << "," << vs.p50 << "," << vs.p99 << ","
        << vs.p999 << "," << vs.max << "\n";
  }
  return failures == 0 ? 0 : 1;
}
