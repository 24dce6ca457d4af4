# Benchmarks (TELE_BUILD_PERF). See perf/README.md for how to run them and the figures measured
# so far; the user-facing tools are in tools/.
find_package(benchmark REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Boost 1.74 REQUIRED)  # spsc_bench's baseline, boost::lockfree::spsc_queue
# bench_version.hpp (--version and the build in every report) for the Google Benchmark ones.
include_directories(${CMAKE_CURRENT_SOURCE_DIR})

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

# The link's authenticated encryption per FT sample and per video frame, against the plain path.
add_executable(tele-crypto-bench net/crypto_bench.cpp)
target_link_libraries(tele-crypto-bench PRIVATE tele::net CLI11::CLI11 tele_options)

# Force path end to end: tele-demo sessions beside the bare loop, medians over repeats.
add_executable(tele-ft-bench ft_path_bench.cpp)
target_link_libraries(tele-ft-bench PRIVATE tele::config tele::process CLI11::CLI11 tele_options)
add_dependencies(tele-ft-bench tele-demo tele-master tele-slave tele-link tele-bare-loop)

# Simulated camera and JPEG codec per frame: render, encode, decode, bytes and compression rate.
add_executable(camera_bench video/camera_bench.cpp)
target_link_libraries(camera_bench PRIVATE tele::sim tele::video benchmark::benchmark
                                           tele_options)

# Master-side JPEG decode per frame: bare tjDecompress2 against JpegDecoder and SlicedJpegDecoder
# (whole frame, and step() slices of 500 and 100 us), with the ratios to the bare call.
add_executable(decode_bench video/decode_bench.cpp)
target_link_libraries(decode_bench PRIVATE tele::video tele::sim ${TELE_TURBOJPEG_LIBRARY}
                                           benchmark::benchmark tele_options)

if(TELE_BUILD_GUI AND TELE_BUILD_TOOLS)
  # The operator window's frame rate beside the force path: gui and headless tele-demo sessions in
  # alternating order (run by tele::tools' session runner), each beside the bare loop; results.csv
  # and summary.md. Needs an X display.
  add_executable(tele-window-bench window_bench.cpp)
  target_link_libraries(tele-window-bench PRIVATE tele::tools tele_options)
  add_dependencies(tele-window-bench tele-demo tele-master tele-slave tele-link tele-bare-loop)
endif()
