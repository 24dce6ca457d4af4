# Benchmarks and perf tools (TELE_BUILD_PERF). See perf/README.md for how to run them and the
# figures measured so far.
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
target_link_libraries(tele-ft-bench PRIVATE tele::config CLI11::CLI11 tele_options)
add_dependencies(tele-ft-bench tele-demo tele-master tele-slave tele-link tele-bare-loop)

# Simulated camera and JPEG codec per frame: render, encode, decode, bytes and compression rate.
add_executable(camera_bench video/camera_bench.cpp)
target_link_libraries(camera_bench PRIVATE tele::drivers tele::video benchmark::benchmark
                                           tele_options)

# Latency sweep (the paper's Figures 8 and 9): tele-demo sessions over a grid of profile
# settings, sweep.csv and two SVG figures. The grid, table and plot code is a library so that
# tests/perf can test it; so is the tele-demo session runner, shared with tele-sync-experiment.
add_library(tele_sweep STATIC sweep/sweep_grid.cpp sweep/sweep_table.cpp sweep/svg_plot.cpp
                              sweep/sweep_figures.cpp sweep/demo_runner.cpp)
target_include_directories(tele_sweep PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/sweep)
target_link_libraries(tele_sweep PUBLIC tele::config nlohmann_json::nlohmann_json
                                 PRIVATE tele_options)
add_executable(tele-sweep sweep/tele_sweep.cpp)
target_link_libraries(tele-sweep PRIVATE tele_sweep tele_options)
add_dependencies(tele-sweep tele-demo tele-master tele-slave tele-link)

# Motion-time calibration (the paper's section 3.4 and Figure 7): drives the profile's arm through
# motions of varied distance, fits Fro(L) = a*L + b and writes the samples, the model and the plot.
add_executable(tele-calibrate calibrate/tele_calibrate.cpp)
target_link_libraries(tele-calibrate PRIVATE tele::engine tele_sweep CLI11::CLI11 tele_options)

# Synchronisation experiment (the paper's sections 4.2/4.3, issue 4): tele-demo sessions per
# sync.mode and one with the motion model started wrong; sync_modes.csv, sync_motions.csv,
# summary.md and three SVG figures. The report code (sync/sync_report.cpp) is tested by test_perf.
add_executable(tele-sync-experiment sync/tele_sync_experiment.cpp sync/sync_report.cpp)
target_include_directories(tele-sync-experiment PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/sync)
target_link_libraries(tele-sync-experiment PRIVATE tele_sweep tele_options)
add_dependencies(tele-sync-experiment tele-demo tele-master tele-slave tele-link)

# Master-side JPEG decode per frame: bare tjDecompress2 against JpegDecoder and SlicedJpegDecoder
# (whole frame, and step() slices of 500 and 100 us), with the ratios to the bare call.
add_executable(decode_bench video/decode_bench.cpp)
target_link_libraries(decode_bench PRIVATE tele::video tele::drivers ${TELE_TURBOJPEG_LIBRARY}
                                           benchmark::benchmark tele_options)

if(TELE_BUILD_GUI)
  # The operator window's frame rate beside the force path: gui and headless tele-demo sessions in
  # alternating order, each beside the bare loop; results.csv and summary.md. Needs an X display.
  add_executable(tele-window-bench window_bench.cpp)
  target_link_libraries(tele-window-bench PRIVATE tele_sweep tele_options)
  add_dependencies(tele-window-bench tele-demo tele-master tele-slave tele-link tele-bare-loop)
endif()

# Soak (issue 6): one long tele-demo session (10 minutes at 1280x720, 30 fps) beside the bare
# loop, each process's resident memory sampled every second; results.csv, summary.md, rss.csv.
# The report code (soak_report.cpp) is tested by test_perf.
add_executable(tele-soak soak.cpp soak_report.cpp)
target_link_libraries(tele-soak PRIVATE tele_sweep tele_options)
add_dependencies(tele-soak tele-demo tele-master tele-slave tele-link tele-bare-loop)
