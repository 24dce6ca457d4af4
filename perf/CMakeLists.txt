# Benchmarks and perf tools (TELE_BUILD_PERF). See perf/README.md for how to run them and the
# figures measured so far.
find_package(benchmark REQUIRED)
find_package(CLI11 REQUIRED)

# Micro-benchmarks of tele::SpscRing against boost::lockfree::spsc_queue.
add_executable(spsc_bench threads/spsc_bench.cpp)
target_link_libraries(spsc_bench PRIVATE tele::threads Boost::headers benchmark::benchmark
                                         tele_options)

# Jitter baseline: a PeriodicThread with an empty tick, for comparison with the haptic loop.
add_executable(tele-bare-loop bare_loop.cpp)
target_link_libraries(tele-bare-loop PRIVATE tele::threads CLI11::CLI11
                                             nlohmann_json::nlohmann_json tele_options)

# net benchmarks: added by the lead
