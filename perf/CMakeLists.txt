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

# Wire codec cost per message on the force path.
add_executable(codec_bench net/codec_bench.cpp)
target_link_libraries(codec_bench PRIVATE tele::net benchmark::benchmark tele_options)

# Force path end to end: tele-demo sessions beside the bare loop, medians over repeats.
add_executable(tele-ft-bench ft_path_bench.cpp)
target_link_libraries(tele-ft-bench PRIVATE tele::config CLI11::CLI11 tele_options)
add_dependencies(tele-ft-bench tele-demo tele-master tele-slave tele-link tele-bare-loop)

# Simulated camera and JPEG codec per frame: render, encode, decode, bytes and compression rate.
add_executable(camera_bench video/camera_bench.cpp)
target_link_libraries(camera_bench PRIVATE tele::drivers tele::video benchmark::benchmark
                                           tele_options)
