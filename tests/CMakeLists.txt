# One doctest executable per module, mirroring the source tree; all run through ctest.
find_package(doctest REQUIRED)

add_library(tele_doctest_main OBJECT support/doctest_main.cpp)
target_link_libraries(tele_doctest_main PUBLIC doctest::doctest)

# tele_add_test(NAME SOURCES... LIBS libs... [LABELS labels...])
function(tele_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES} $<TARGET_OBJECTS:tele_doctest_main>)
  target_link_libraries(${name} PRIVATE ${T_LIBS} doctest::doctest tele_options)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  add_test(NAME ${name} COMMAND ${name})
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()

# Counting global operator new (support/counting_new.hpp), for tests of code that must not
# allocate outside a real-time section: link it into a test executable, never into a library.
add_library(tele_counting_new OBJECT support/counting_new.cpp)
target_include_directories(tele_counting_new PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tele_counting_new PRIVATE tele_options)

tele_add_test(test_core
  SOURCES core/test_histogram.cpp core/test_teleop_mapping.cpp core/test_force_mapping.cpp
          core/test_motion_model.cpp core/test_fixed_ring.cpp
  LIBS tele::core tele_counting_new)
# Real-time guard (support/rt_guard.hpp): malloc/lock/wait/write interposers that count calls
# made inside tele real-time sections. Link it into a test executable, never into a library.
add_library(tele_rt_guard OBJECT support/rt_guard.cpp)
target_include_directories(tele_rt_guard PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(tele_rt_guard PUBLIC tele::threads ${CMAKE_DL_LIBS} PRIVATE tele_options)

tele_add_test(test_threads
  SOURCES threads/test_spsc_ring.cpp threads/test_mailbox.cpp threads/test_periodic_thread.cpp
          threads/test_rt_log.cpp threads/test_rt_guard.cpp
  LIBS tele::threads tele_rt_guard LABELS threaded)
tele_add_test(test_drivers
  SOURCES drivers/test_arm_mirror.cpp drivers/test_pointer_stylus.cpp
  LIBS tele::sim tele_rt_guard tele_counting_new)
tele_add_test(test_arm
  SOURCES arm/test_kinematics.cpp arm/test_motion_planner.cpp arm/test_servo_tracker.cpp
  LIBS tele::sim tele_rt_guard tele_counting_new)
tele_add_test(test_sim
  SOURCES sim/test_sim_arm.cpp sim/test_sim_fts.cpp sim/test_scripted_operator.cpp
          sim/test_sim_camera.cpp sim/test_hand_stylus.cpp
  LIBS tele::sim tele_rt_guard tele_counting_new)
tele_add_test(test_physics
  SOURCES sim/test_mujoco_arm.cpp
  LIBS tele::sim tele_rt_guard tele_counting_new)
tele_add_test(test_video
  SOURCES video/test_jpeg.cpp video/test_frame_pool.cpp video/test_sliced_jpeg_decoder.cpp
          video/test_frame_exchange.cpp
  LIBS tele::video tele::sim tele_rt_guard ${TELE_TURBOJPEG_LIBRARY} LABELS threaded)
tele_add_test(test_net
  SOURCES net/test_wire.cpp net/test_clock_sync.cpp net/test_link_emulator.cpp
          net/test_video_fragments.cpp net/test_secure_session.cpp net/test_udp_channel.cpp
          net/test_wire_golden.cpp net/test_wire_codec.cpp net/test_sim_network.cpp
  LIBS tele::net tele_rt_guard LABELS threaded)
target_compile_definitions(test_net PRIVATE
  TELE_WIRE_GOLDEN="${CMAKE_CURRENT_SOURCE_DIR}/net/golden/wire_v1.txt")
# Child processes (process/): exit statuses, where the output goes, the environment, process
# groups, stopping, timeouts; on /bin/sh and the coreutils, about 2 s.
tele_add_test(test_process
  SOURCES process/test_process.cpp
  LIBS tele::process)
tele_add_test(test_config
  SOURCES config/test_profile.cpp config/test_motion_model_file.cpp
  LIBS tele::config)
tele_add_test(test_engine
  SOURCES engine/test_phase_aligner.cpp engine/test_engines.cpp engine/test_camera_command.cpp
          engine/test_command_gate.cpp engine/test_vr_sync.cpp engine/test_security.cpp
          engine/test_safety.cpp engine/test_safety_supervisor.cpp engine/test_ft_stream.cpp
          engine/test_master_components.cpp engine/test_passivity.cpp
          engine/test_local_model.cpp
  LIBS tele::engine tele::sim tele_rt_guard LABELS threaded)
# The engines' private components (engine/src/) are tested on their own too.
target_include_directories(test_engine PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../engine/src)
tele_add_test(test_integration
  SOURCES integration/test_processes.cpp
  LIBS tele::net tele::core tele::process LABELS "threaded;integration")
target_compile_definitions(test_integration PRIVATE TELE_APPS_DIR="$<TARGET_FILE_DIR:tele-demo>")
add_dependencies(test_integration tele-demo tele-master tele-slave tele-link tele-keygen)
set_tests_properties(test_integration PROPERTIES TIMEOUT 300)
# Long links (250 ms and 1.5 s one way): the whole engine through tele-demo, about 130 s.
tele_add_test(test_long_delay
  SOURCES integration/test_long_delay.cpp
  LIBS tele::net tele::core tele::process LABELS "threaded;integration")
target_compile_definitions(test_long_delay PRIVATE TELE_APPS_DIR="$<TARGET_FILE_DIR:tele-demo>")
add_dependencies(test_long_delay tele-demo tele-master tele-slave tele-link)
set_tests_properties(test_long_delay PROPERTIES TIMEOUT 400)
# Faults mid-session (issue 6): slave, link and master started one by one, killed, restarted
# and the link changed under them; about 45 s, under AddressSanitizer too.
tele_add_test(test_faults
  SOURCES integration/test_faults.cpp
  LIBS tele::net tele::core tele::process LABELS "threaded;integration")
target_compile_definitions(test_faults PRIVATE TELE_APPS_DIR="$<TARGET_FILE_DIR:tele-slave>")
add_dependencies(test_faults tele-master tele-slave tele-link)
set_tests_properties(test_faults PROPERTIES TIMEOUT 300)

# Fuzz targets: their corpus replays (every build) and, with TELE_FUZZ=ON, the fuzzers.
add_subdirectory(fuzz)

if(TELE_BUILD_TOOLS)
  # The tools' library (tools/): tele-sweep's grid, table and figures, tele-sync-experiment's and
  # tele-soak's reports, the CSV and SVG writers, all fed synthetic metrics.
  tele_add_test(test_tools
    SOURCES tools/test_sweep_grid.cpp tools/test_sweep_table.cpp tools/test_svg_plot.cpp
            tools/test_sync_report.cpp tools/test_soak_report.cpp tools/test_bilateral_model.cpp
    LIBS tele::tools)
  # Whole sessions in lockstep on virtual time, and one beside a real-time tele-demo session.
  tele_add_test(test_lockstep
    SOURCES tools/test_lockstep.cpp
    LIBS tele::lockstep tele::tools LABELS integration)
  add_dependencies(test_lockstep tele-demo tele-master tele-slave tele-link)
  set_tests_properties(test_lockstep PROPERTIES TIMEOUT 300)
  # The closed haptic loop on virtual time: stable without delay, unstable over a long one.
  tele_add_test(test_bilateral
    SOURCES tools/test_bilateral.cpp
    LIBS tele::lockstep)
  # The real tele-sweep on a tiny grid (about 10 s).
  tele_add_test(test_sweep_integration
    SOURCES tools/test_tele_sweep.cpp
    LIBS tele::tools tele::net LABELS "threaded;integration")
  target_compile_definitions(test_sweep_integration PRIVATE
                             TELE_SWEEP_DIR="$<TARGET_FILE_DIR:tele-sweep>")
  add_dependencies(test_sweep_integration tele-sweep tele-demo tele-master tele-slave tele-link)
  set_tests_properties(test_sweep_integration PROPERTIES TIMEOUT 300)
  # The real tele-calibrate in virtual time on the simulated arm (about a second).
  tele_add_test(test_calibrate_integration
    SOURCES tools/test_tele_calibrate.cpp
    LIBS tele::config tele::net tele::process LABELS integration)
  target_compile_definitions(test_calibrate_integration PRIVATE
                             TELE_CALIBRATE_DIR="$<TARGET_FILE_DIR:tele-calibrate>")
  add_dependencies(test_calibrate_integration tele-calibrate)
endif()

if(TELE_BUILD_GUI)
  # GUI tests need an X display: each runs under xvfb-run (its own Xvfb, Mesa's llvmpipe).
  # -noreset: GLFW's connection closing must not make the server reset under the next window.
  find_package(X11 REQUIRED)
  find_program(TELE_XVFB_RUN xvfb-run REQUIRED)
  function(tele_add_gui_test name)
    cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
    add_executable(${name} ${T_SOURCES} $<TARGET_OBJECTS:tele_doctest_main>)
    target_link_libraries(${name} PRIVATE ${T_LIBS} doctest::doctest tele_options)
    target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
    add_test(NAME ${name} COMMAND ${TELE_XVFB_RUN} -a -s "-screen 0 1920x1080x24 -noreset"
                                  $<TARGET_FILE:${name}>)
    # Under AddressSanitizer, Mesa's llvmpipe is not clean: LLVM 15's MCJIT frees with free() what
    # it allocated with new, and the driver, unloaded at exit, leaves allocations LeakSanitizer can
    # no longer attribute. Those two checks are off for the GUI tests only.
    set_tests_properties(${name} PROPERTIES LABELS gui ENVIRONMENT
      "LIBGL_ALWAYS_SOFTWARE=1;ASAN_OPTIONS=detect_leaks=0:alloc_dealloc_mismatch=0")
  endfunction()
  tele_add_gui_test(test_gui_scene SOURCES gui/test_scene_renderer.cpp
    LIBS tele::gui_scene glfw tele_counting_new)
  tele_add_gui_test(test_gui_window
    SOURCES gui/test_operator_window.cpp gui/x_input.cpp
    LIBS tele::gui tele::engine tele::sim X11::X11 X11::Xtst PkgConfig::STB)
  set_tests_properties(test_gui_window PROPERTIES TIMEOUT 300)
  tele_add_gui_test(test_gui_demo SOURCES gui/test_gui_demo.cpp
    LIBS tele::net tele::core tele::process)
  target_link_libraries(test_gui_demo PRIVATE PkgConfig::STB)
  target_compile_definitions(test_gui_demo PRIVATE TELE_APPS_DIR="$<TARGET_FILE_DIR:tele-demo>")
  add_dependencies(test_gui_demo tele-demo tele-master tele-slave tele-link)
  set_tests_properties(test_gui_demo PROPERTIES TIMEOUT 300 LABELS "gui;integration")
endif()
