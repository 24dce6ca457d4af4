// Wire codec cost per message: encode and decode of the FT sample and command, the two messages
// on the force path, and the rejection of foreign traffic.
#include <benchmark/benchmark.h>

#include <array>

#include "bench_version.hpp"
#include "tele/net/wire.hpp"

namespace {

using namespace tele;
using namespace tele::net;

FtSampleMsg ftSample() {
  FtSampleMsg f;
  f.sample_index = 123456;
  f.sensed_ns = 987654321;
  f.w_sensor.force_N = Vec3(1.0, -2.0, 9.5);
  f.w_sensor.torque_Nm = Vec3(0.01, 0.02, 0.03);
  f.R_base_sensor = Quat(Eigen::AngleAxisd(0.5, Vec3::UnitY()));
  return f;
}

CommandMsg command() {
  CommandMsg c;
  c.X_base_hand.p = Vec3(0.4, 0.1, 0.2);
  c.X_base_hand.q = Quat(Eigen::AngleAxisd(0.2, Vec3::UnitZ()));
  return c;
}

void encodeBench(benchmark::State& state, const Payload& p) {
  std::array<uint8_t, kMaxDatagram> buf{};
  uint32_t seq = 0;
  for (auto _ : state) {
    const size_t n = encode(Header{typeOf(p), ++seq, 42}, p, buf);
    benchmark::DoNotOptimize(n);
    benchmark::DoNotOptimize(buf.data());
  }
}

void decodeBench(benchmark::State& state, const Payload& p) {
  std::array<uint8_t, kMaxDatagram> buf{};
  const size_t n = encode(Header{typeOf(p), 1, 42}, p, buf);
  Message m;
  for (auto _ : state) {
    const DecodeError e = decode({buf.data(), n}, m);
    benchmark::DoNotOptimize(e);
    benchmark::DoNotOptimize(m);
  }
}

void BM_EncodeFtSample(benchmark::State& s) {
  encodeBench(s, ftSample());
}
void BM_DecodeFtSample(benchmark::State& s) {
  decodeBench(s, ftSample());
}
void BM_EncodeCommand(benchmark::State& s) {
  encodeBench(s, command());
}
void BM_DecodeCommand(benchmark::State& s) {
  decodeBench(s, command());
}

void BM_RejectForeign(benchmark::State& state) {
  std::array<uint8_t, 512> junk{};
  junk.fill(0x5A);
  Message m;
  for (auto _ : state) benchmark::DoNotOptimize(decode(junk, m));
}

BENCHMARK(BM_EncodeFtSample);
BENCHMARK(BM_DecodeFtSample);
BENCHMARK(BM_EncodeCommand);
BENCHMARK(BM_DecodeCommand);
BENCHMARK(BM_RejectForeign);

}  // namespace

int main(int argc, char** argv) {
  return tele::perf::benchmarkMain(argc, argv, "codec_bench");
}
