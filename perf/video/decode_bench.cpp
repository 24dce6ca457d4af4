// JPEG decode per frame on the master: bare TurboJPEG (tjDecompress2, the baseline), JpegDecoder,
// SlicedJpegDecoder whole-frame, and SlicedJpegDecoder in step() slices of 500 µs and 100 µs, on
// SimCamera frames at 1280x720 and 1920x1080 encoded at quality 50 and 95 by JpegEncoder. After
// the runs it prints each variant's per-frame real and CPU time against the baseline's (medians
// when run with repetitions). The sliced runs also count the steps per frame, the first step's time
// (it runs jpeg_start_decompress) and how far steps overran their deadline.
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

#include "tele/core/clock.hpp"
#include "tele/drivers/sim_arm.hpp"
#include "tele/drivers/sim_camera.hpp"
#include "tele/drivers/work_cell.hpp"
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

// (d) SlicedJpegDecoder in step() slices of kSliceUs until the frame is done, as the
// single-thread master runs it (without the haptic work between the slices).
template <int64_t kSliceUs>
void BM_Sliced(benchmark::State& state) {
  EncodedFrame f;
  if (!setUp(state, f)) return;
  tele::video::SlicedJpegDecoder dec;
  RgbFrame out(f.width, f.height);
  int64_t steps = 0;
  int64_t first_step_ns = 0;
  int64_t overrun_max_ns = 0;
  int64_t overrun_sum_ns = 0;
  int64_t overruns = 0;
  for (auto _ : state) {
    if (dec.begin(f.jpeg, out) != JpegStatus::kOk) {
      state.SkipWithError(dec.lastError());
      break;
    }
    SliceStatus s = SliceStatus::kInProgress;
    bool first = true;
    while (s == SliceStatus::kInProgress) {
      const int64_t start_ns = tele::nowNs();
      const int64_t deadline_ns = start_ns + kSliceUs * tele::kNsPerUs;
      s = dec.step(deadline_ns);
      const int64_t end_ns = tele::nowNs();
      ++steps;
      if (first) first_step_ns += end_ns - start_ns;
      first = false;
      // A step that stopped for its deadline: how late it returned.
      if (s == SliceStatus::kInProgress) {
        const int64_t late_ns = std::max<int64_t>(0, end_ns - deadline_ns);
        overrun_max_ns = std::max(overrun_max_ns, late_ns);
        overrun_sum_ns += late_ns;
        ++overruns;
      }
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
  state.counters["overrun_max_us"] = tele::nsToUs(overrun_max_ns);
  state.counters["overrun_mean_us"] =
      overruns > 0 ? tele::nsToUs(overrun_sum_ns) / static_cast<double>(overruns) : 0.0;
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
      const std::string& variant = r.run_name.function_name;
      if (variant == "BM_FirstStep") continue;  // not a whole frame
      if (std::find(variants_.begin(), variants_.end(), variant) == variants_.end()) {
        variants_.push_back(variant);
      }
      if (std::find(labels_.begin(), labels_.end(), r.report_label) == labels_.end()) {
        labels_.push_back(r.report_label);
      }
      times_us_[{r.report_label, variant}] = {r.GetAdjustedRealTime(), r.GetAdjustedCPUTime()};
    }
  }

  void Finalize() override {
    ConsoleReporter::Finalize();
    std::FILE* out = stdout;
    std::fprintf(out, "\nPer frame, real / CPU time in us, and their ratios to bare %s:\n",
                 kBaseline);
    for (const std::string& label : labels_) {
      const auto base = times_us_.find({label, kBaseline});
      if (base == times_us_.end() || base->second.first <= 0.0 || base->second.second <= 0.0) {
        continue;
      }
      for (const std::string& v : variants_) {
        const auto t = times_us_.find({label, v});
        if (t == times_us_.end()) continue;
        std::fprintf(out, "  %-16s %-18s %8.0f / %8.0f   %.3f / %.3f\n", label.c_str(), v.c_str(),
                     t->second.first, t->second.second, t->second.first / base->second.first,
                     t->second.second / base->second.second);
      }
    }
    std::fflush(out);
  }

 private:
  std::vector<std::string> variants_;
  std::vector<std::string> labels_;
  std::map<std::pair<std::string, std::string>, std::pair<double, double>> times_us_;  // real, CPU
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
