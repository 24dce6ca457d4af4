// The slave's video path per frame: SimCamera render, JPEG encode and JPEG decode at 640x480,
// 1280x720 and 1920x1080, qualities 50, 90 and 95, with the encoded size and the compression rate
// (1 - bytes / (w * h * 3)) as counters.
//
//   camera_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//   camera_bench --save_frame=/tmp/sim_camera.jpg   # also writes one 1280x720 frame (quality 95)
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "bench_version.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"

namespace {

using tele::video::JpegStatus;
using tele::video::RgbFrame;

constexpr int kQualities[] = {50, 90, 95};

// The arm at home in the standard cell, and a camera of the given size looking at it.
struct Scene {
  tele::SimArm arm{tele::SimArmParams{}};
  tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCamera camera;
  RgbFrame frame;
  int64_t t_ns = 0;

  Scene(int width, int height) : camera(arm, cell, params(width, height)), frame(width, height) {}

  static tele::SimCameraParams params(int width, int height) {
    tele::SimCameraParams p;
    p.format.width = width;
    p.format.height = height;
    return p;
  }
  bool render() {
    t_ns += 33'333'333;
    const tele::CaptureResult r =
        camera.capture(t_ns, {frame.data(), frame.width(), frame.height(), frame.stride()});
    frame.setCaptureNs(r.capture_ns);
    return r.ok;
  }
};

int widthOf(int64_t i) {
  return tele::SimCamera::kStandardResolutions[static_cast<size_t>(i)][0];
}
int heightOf(int64_t i) {
  return tele::SimCamera::kStandardResolutions[static_cast<size_t>(i)][1];
}

void setCodecCounters(benchmark::State& state, size_t bytes, int width, int height) {
  const double raw = static_cast<double>(width) * height * 3.0;
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["compression"] = 1.0 - static_cast<double>(bytes) / raw;
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_Render(benchmark::State& state) {
  Scene s(widthOf(state.range(0)), heightOf(state.range(0)));
  for (auto _ : state) {
    if (!s.render()) state.SkipWithError("capture failed");
    benchmark::DoNotOptimize(s.frame.data());
    benchmark::ClobberMemory();
  }
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(std::to_string(s.frame.width()) + "x" + std::to_string(s.frame.height()));
}

void BM_Encode(benchmark::State& state) {
  Scene s(widthOf(state.range(0)), heightOf(state.range(0)));
  s.render();
  tele::video::JpegEncoder enc({.max_width = s.frame.width(),
                                .max_height = s.frame.height(),
                                .quality = static_cast<int>(state.range(1))});
  size_t bytes = 0;
  for (auto _ : state) {
    const tele::video::JpegEncodeResult r = enc.encode(s.frame);
    if (r.status != JpegStatus::kOk) state.SkipWithError(enc.lastError());
    bytes = r.bytes.size();
    benchmark::DoNotOptimize(r.bytes.data());
  }
  setCodecCounters(state, bytes, s.frame.width(), s.frame.height());
  state.SetLabel(std::to_string(s.frame.width()) + "x" + std::to_string(s.frame.height()) + " q" +
                 std::to_string(state.range(1)));
}

void BM_Decode(benchmark::State& state) {
  Scene s(widthOf(state.range(0)), heightOf(state.range(0)));
  s.render();
  tele::video::JpegEncoder enc({.max_width = s.frame.width(),
                                .max_height = s.frame.height(),
                                .quality = static_cast<int>(state.range(1))});
  const tele::video::JpegEncodeResult r = enc.encode(s.frame);
  const std::vector<uint8_t> jpeg(r.bytes.begin(), r.bytes.end());
  tele::video::JpegDecoder dec;
  RgbFrame out(s.frame.width(), s.frame.height());
  for (auto _ : state) {
    if (dec.decode(jpeg, out) != JpegStatus::kOk) state.SkipWithError(dec.lastError());
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  setCodecCounters(state, jpeg.size(), s.frame.width(), s.frame.height());
  state.counters["psnr_dB"] = tele::video::psnrDb(s.frame, out);
  state.SetLabel(std::to_string(s.frame.width()) + "x" + std::to_string(s.frame.height()) + " q" +
                 std::to_string(state.range(1)));
}

void codecArgs(benchmark::internal::Benchmark* b) {
  for (int64_t r = 0; r < 3; ++r) {
    for (const int q : kQualities) b->Args({r, q});
  }
}

BENCHMARK(BM_Render)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Encode)->Apply(codecArgs)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Decode)->Apply(codecArgs)->Unit(benchmark::kMillisecond);

// --save_frame=PATH: one 1280x720 frame of the default scene as a quality-95 JPEG.
bool saveFrame(const std::string& path) {
  Scene s(1280, 720);
  s.render();
  tele::video::JpegEncoder enc({.max_width = 1280, .max_height = 720, .quality = 95});
  const tele::video::JpegEncodeResult r = enc.encode(s.frame);
  if (r.status != JpegStatus::kOk) return false;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return false;
  const bool ok = std::fwrite(r.bytes.data(), 1, r.bytes.size(), f) == r.bytes.size();
  return std::fclose(f) == 0 && ok;
}

}  // namespace

int main(int argc, char** argv) {
  if (tele::perf::versionRequested(argc, argv, "camera_bench")) return 0;
  benchmark::Initialize(&argc, argv);
  const std::string save_flag = "--save_frame=";
  if (argc == 2 && std::string(argv[1]).rfind(save_flag, 0) == 0) {
    const std::string path = std::string(argv[1]).substr(save_flag.size());
    if (!saveFrame(path)) {
      std::fprintf(stderr, "camera_bench: cannot write %s\n", path.c_str());
      return 1;
    }
    std::printf("wrote %s\n", path.c_str());
    return 0;
  }
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
