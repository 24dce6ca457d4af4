// --version for the Google Benchmark executables, and the build that ran in each report's
// context ("tele": name, version, git revision), so that a figure says what produced it.
//
//   int main(int argc, char** argv) { return tele::perf::benchmarkMain(argc, argv, "spsc_bench"); }
#pragma once

#include <benchmark/benchmark.h>

#include <cstdio>
#include <string_view>

#include "tele/core/version.hpp"

namespace tele::perf {

// True (the version printed) when --version was asked for; otherwise records the build in the
// benchmark context. Call before benchmark::Initialize.
inline bool versionRequested(int argc, char** argv, const char* name) {
  for (int i = 1; i < argc; ++i) {
    if (std::string_view(argv[i]) == "--version") {
      std::puts(versionLine(name).c_str());
      return true;
    }
  }
  benchmark::AddCustomContext("tele", versionLine(name));
  return false;
}

// BENCHMARK_MAIN() with the above.
inline int benchmarkMain(int argc, char** argv, const char* name) {
  if (versionRequested(argc, argv, name)) return 0;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

}  // namespace tele::perf
