// JPEG decode per frame on the master: bare TurboJPEG (tjDecompress2, the baseline), JpegDecoder,
// SlicedJpegDecoder whole-frame, and SlicedJpegDecoder in step() slices of 500 µs, 100 µs and 0
// (a deadline always passed: one libjpeg call per step), on SimCamera frames at 1280x720 and
// 1920x1080 encoded at quality 50 and 95 by JpegEncoder. After the runs it prints each variant's
// per-frame real and CPU time and their ratios to the baseline's (medians when run with
// repetitions). The sliced runs also count the steps per frame, the first step's time (it runs
// jpeg_start_decompress) and the p50/p99/max of how late the other steps returned after their
// deadline; BM_FirstStep times begin() plus a first step whose deadline has already passed, the
// shortest a frame's first slice can be.
//
//   decode_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "bench_version.hpp"
#include "tele/arm/work_cell.hpp"
#include "tele/core/clock.hpp"
#include "tele/sim/sim_arm.hpp"
#include "tele/sim/sim_camera.hpp"
#include "tele/video/frame.hpp"
#include "tele/video/jpeg.hpp"
#include "tele/video/sliced_jpeg_decoder.hpp"

namespace {

using tele::video::JpegStatus;
using tele::video::RgbFrame;
using tele::video::SliceStatus;

constexpr int kSizes[][2] = {{1280, 720}, {1920, 1080}};
constexpr int kQualities[] = {50, 95};
constexpr const char* kBaseline = "BM_TjDecompress2";
// Rows of the ratio table, in this order whatever order the runs came in.
constexpr const char* kVariants[] = {kBaseline,        "BM_JpegDecoder", "BM_SlicedWhole",
                                     "BM_Sliced<500>", "BM_Sliced<100>", "BM_Sliced<0>"};

// One SimCamera frame (arm at home in the standard cell, sensor noise on), JPEG-encoded.
struct EncodedFrame {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> jpeg;
  std::string label;
};

EncodedFrame encodedFrame(const benchmark::State& state) {
  const int width = kSizes[state.range(0)][0];
  const int height = kSizes[state.range(0)][1];
  const int quality = static_cast<int>(state.range(1));
  const tele::SimArm arm{tele::SimArmParams{}};
  const tele::WorkCell cell = tele::WorkCell::standard();
  tele::SimCameraParams p;
  p.format.width = width;
  p.format.height = height;
  tele::SimCamera camera(arm, cell, p);
  RgbFrame frame(width, height);
  EncodedFrame f;
  f.width = width;
  f.height = height;
  f.label = std::to_string(width) + "x" + std::to_string(height) + " q" + std::to_string(quality);
  if (!camera.capture(33'333'333, {frame.data(), width, height, frame.stride()}).ok) return f;
  tele::video::JpegEncoder enc({.max_width = width, .max_height = height, .quality = quality});
  const tele::video::JpegEncodeResult r = enc.encode(frame);
  if (r.status == JpegStatus::kOk) f.jpeg.assign(r.bytes.begin(), r.bytes.end());
  return f;
}

// Shared set-up: the frame, its label, the bytes counter; false (and the run skipped) on failure.
bool setUp(benchmark::State& state, EncodedFrame& f) {
  f = encodedFrame(state);
  state.SetLabel(f.label);
  state.counters["bytes"] = static_cast<double>(f.jpeg.size());
  if (f.jpeg.empty()) {
    state.SkipWithError("render or encode failed");
    return false;
  }
  return true;
}

// (a) The baseline: TurboJPEG alone, handle made once, default flags, RGB.
void BM_TjDecompress2(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tjhandle handle = tjInitDecompress();
  std::vector<uint8_t> out(static_cast<size_t>(f.width) * static_cast<size_t>(f.height) * 3);
  for (auto _ : state) {
    if (tjDecompress2(handle, f.jpeg.data(), static_cast<unsigned long>(f.jpeg.size()), out.data(),
                      f.width, f.width * 3, f.height, TJPF_RGB, 0) != 0) {
      state.SkipWithError(tjGetErrorStr2(handle));
      break;
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  tjDestroy(handle);
}

// (b) JpegDecoder::decode: a header read, then tjDecompress2 with STOPONWARNING | LIMITSCANS.
void BM_JpegDecoder(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tele::video::JpegDecoder dec;
  RgbFrame out(f.width, f.height);
  for (auto _ : state) {
    if (dec.decode(f.jpeg, out) != JpegStatus::kOk) {
      state.SkipWithError(dec.lastError());
      break;
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
}

// (c) SlicedJpegDecoder::decode: the whole frame in one step.
void BM_SlicedWhole(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tele::video::SlicedJpegDecoder dec;
  RgbFrame out(f.width, f.height);
  for (auto _ : state) {
    if (dec.decode(f.jpeg, out) != JpegStatus::kOk) {
      state.SkipWithError(dec.lastError());
      break;
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
}

// Percentile q (0..1) of the samples, which it sorts; 0 when there are none.
double percentileUs(std::vector<int64_t>& samples_ns, double q) {
  if (samples_ns.empty()) return 0.0;
  std::sort(samples_ns.begin(), samples_ns.end());
  const auto i = static_cast<size_t>(q * static_cast<double>(samples_ns.size() - 1));
  return tele::nsToUs(samples_ns[i]);
}

// (d) SlicedJpegDecoder in step() slices of kSliceUs until the frame is done, as the
// single-thread master runs it (without the haptic work between the slices). kSliceUs = 0 gives
// every step a deadline already passed: one jpeg_read_scanlines call each, the finest slicing.
template <int64_t kSliceUs>
void BM_Sliced(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tele::video::SlicedJpegDecoder dec;
  RgbFrame out(f.width, f.height);
  int64_t steps = 0;
  int64_t first_step_ns = 0;
  // How late each step that stopped for its deadline returned (for kSliceUs = 0: how long it
  // took), kept in memory reserved here so that recording does not allocate.
  std::vector<int64_t> late_ns;
  late_ns.reserve(size_t{1} << 21);
  for (auto _ : state) {
    if (dec.begin(f.jpeg, out) != JpegStatus::kOk) {
      state.SkipWithError(dec.lastError());
      break;
    }
    SliceStatus s = SliceStatus::kInProgress;
    bool first = true;
    while (s == SliceStatus::kInProgress) {
      const int64_t start_ns = tele::nowNs();
      const int64_t deadline_ns = kSliceUs == 0 ? 0 : start_ns + kSliceUs * tele::kNsPerUs;
      s = dec.step(deadline_ns);
      const int64_t end_ns = tele::nowNs();
      ++steps;
      if (first) first_step_ns += end_ns - start_ns;
      if (s == SliceStatus::kInProgress && !first && late_ns.size() < late_ns.capacity()) {
        late_ns.push_back(end_ns - std::max(deadline_ns, start_ns));
      }
      first = false;
    }
    if (s != SliceStatus::kDone) {
      state.SkipWithError(dec.lastError());
      break;
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  const double frames = static_cast<double>(std::max<int64_t>(1, state.iterations()));
  state.counters["steps"] = static_cast<double>(steps) / frames;
  state.counters["first_step_us"] = tele::nsToUs(first_step_ns) / frames;
  state.counters["late_p50_us"] = percentileUs(late_ns, 0.5);
  state.counters["late_p99_us"] = percentileUs(late_ns, 0.99);
  state.counters["late_max_us"] = percentileUs(late_ns, 1.0);
}

// What a frame's first slice cannot go below: begin() (the header) and a first step() with its
// deadline already passed (jpeg_start_decompress and one row group), then abort().
void BM_FirstStep(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tele::video::SlicedJpegDecoder dec;
  RgbFrame out(f.width, f.height);
  int64_t begin_ns = 0;
  for (auto _ : state) {
    const int64_t t0_ns = tele::nowNs();
    if (dec.begin(f.jpeg, out) != JpegStatus::kOk) {
      state.SkipWithError(dec.lastError());
      break;
    }
    begin_ns += tele::nowNs() - t0_ns;
    if (dec.step(0) != SliceStatus::kInProgress) {
      state.SkipWithError("the first step did not stop at its deadline");
      break;
    }
    dec.abort();
    benchmark::DoNotOptimize(out.data());
  }
  const double frames = static_cast<double>(std::max<int64_t>(1, state.iterations()));
  state.counters["begin_us"] = tele::nsToUs(begin_ns) / frames;
}

void frameArgs(benchmark::internal::Benchmark* b) {
  for (int64_t size = 0; size < 2; ++size) {
    for (const int q : kQualities) b->Args({size, q});
  }
  b->Unit(benchmark::kMicrosecond);
}

BENCHMARK(BM_TjDecompress2)->Apply(frameArgs);
BENCHMARK(BM_JpegDecoder)->Apply(frameArgs);
BENCHMARK(BM_SlicedWhole)->Apply(frameArgs);
BENCHMARK_TEMPLATE(BM_Sliced, 500)->Apply(frameArgs);
BENCHMARK_TEMPLATE(BM_Sliced, 100)->Apply(frameArgs);
BENCHMARK_TEMPLATE(BM_Sliced, 0)->Apply(frameArgs);
BENCHMARK(BM_FirstStep)->Apply(frameArgs);

// The console output, then a table of each variant's per-frame time over the baseline's: the
// medians when the runs have repetitions, the single runs otherwise.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  RatioReporter() : benchmark::ConsoleReporter(OO_Tabular) {}

  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      const bool single = r.run_type == Run::RT_Iteration && r.repetitions <= 1;
      const bool median = r.run_type == Run::RT_Aggregate && r.aggregate_name == "median";
      if (r.error_occurred || !(single || median)) continue;
      times_us_[{r.report_label, r.run_name.function_name}] = {r.GetAdjustedRealTime(),
                                                               r.GetAdjustedCPUTime()};
    }
  }

  void Finalize() override {
    ConsoleReporter::Finalize();
    std::FILE* out = stdout;
    std::fprintf(out, "\nPer frame, real / CPU time in us, and their ratios to bare %s:\n",
                 kBaseline);
    for (const auto& size : kSizes) {
      for (const int q : kQualities) {
        printRatios(out, std::to_string(size[0]) + "x" + std::to_string(size[1]) + " q" +
                             std::to_string(q));
      }
    }
    std::fflush(out);
  }

 private:
  // One table block: each variant's times for the frame `label` over the baseline's.
  void printRatios(std::FILE* out, const std::string& label) const {
    const auto base = times_us_.find({label, kBaseline});
    if (base == times_us_.end() || base->second.first <= 0.0 || base->second.second <= 0.0) {
      return;
    }
    for (const char* v : kVariants) {
      const auto t = times_us_.find({label, v});
      if (t == times_us_.end()) continue;
      std::fprintf(out, "  %-16s %-16s %8.0f / %8.0f   %.3f / %.3f\n", label.c_str(), v,
                   t->second.first, t->second.second, t->second.first / base->second.first,
                   t->second.second / base->second.second);
    }
  }

  // (frame label, benchmark) -> (real, CPU) time per frame, us.
  std::map<std::pair<std::string, std::string>, std::pair<double, double>> times_us_;
};

}  // namespace

int main(int argc, char** argv) {
  if (tele::perf::versionRequested(argc, argv, "decode_bench")) return 0;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
