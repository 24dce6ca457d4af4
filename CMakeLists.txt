cmake_minimum_required(VERSION 3.25)
project(tele VERSION 0.1.0 LANGUAGES CXX)

# tele: a real-time haptic tele-manipulation engine.
# Each top-level folder is one library target with a tele:: alias; data flows
# core -> {threads, net, drivers, arm, video} -> config -> {sim, engine} -> gui -> apps, and on
# to the tools (docs/architecture.md). process (child processes) needs only core; apps, tools,
# benchmarks and tests run programs through it.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Position-independent, so that the libraries can go into an embedder's shared objects.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

set(TELE_TOP_LEVEL ${PROJECT_IS_TOP_LEVEL})
# A default build type only when tele is the project, never into a parent project's cache.
if(TELE_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(TELE_WERROR "Treat warnings as errors" OFF)
option(TELE_BUILD_TESTS "Build the test suite" ${TELE_TOP_LEVEL})
option(TELE_BUILD_TOOLS "Build the user-facing tools (tools/: tele-sweep, tele-calibrate, ...)"
       ${TELE_TOP_LEVEL})
option(TELE_BUILD_PERF "Build the benchmarks (perf/)" ${TELE_TOP_LEVEL})
option(TELE_BUILD_GUI "Build the operator window (gui/: GLFW, Dear ImGui, libepoxy)" ON)
option(TELE_INSTALL "Install rules and the package config (cmake --install)" ${TELE_TOP_LEVEL})
set(TELE_SANITIZE "" CACHE STRING "Sanitizers: empty, 'address,undefined' or 'thread'")
# libFuzzer targets (tests/fuzz, docs/fuzzing.md; scripts/fuzz.sh): clang only; the whole build
# gets ASan+UBSan and libFuzzer's coverage instrumentation, the libraries included.
option(TELE_FUZZ "Build the libFuzzer targets (clang; implies TELE_SANITIZE=address,undefined)" OFF)
if(TELE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TELE_FUZZ=ON needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  if(TELE_SANITIZE AND NOT TELE_SANITIZE STREQUAL "address,undefined")
    message(FATAL_ERROR "TELE_FUZZ=ON builds with address,undefined, not '${TELE_SANITIZE}'")
  endif()
  set(TELE_SANITIZE "address,undefined")
endif()

include(GNUInstallDirs)
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_path(TOMLPP_INCLUDE_DIR toml++/toml.h REQUIRED)
find_path(ASIO_INCLUDE_DIR asio.hpp REQUIRED)

# Common compile options for our own targets.
add_library(tele_options INTERFACE)
target_compile_options(tele_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                                              -Wno-sign-conversion)
if(TELE_WERROR)
  target_compile_options(tele_options INTERFACE -Werror)
endif()
if(TELE_SANITIZE)
  target_compile_options(tele_options INTERFACE -fsanitize=${TELE_SANITIZE} -fno-omit-frame-pointer
                                                -fno-sanitize-recover=all)
  target_link_options(tele_options INTERFACE -fsanitize=${TELE_SANITIZE})
  if(TELE_FUZZ)
    target_compile_options(tele_options INTERFACE -fsanitize=fuzzer-no-link)
  endif()
  if(TELE_SANITIZE MATCHES "thread" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # Asio's handler fences trip GCC's "atomic_thread_fence is not supported with TSan" warning.
    target_compile_options(tele_options INTERFACE -Wno-tsan)
  endif()
endif()

add_library(tele_asio INTERFACE)
target_include_directories(tele_asio SYSTEM INTERFACE ${ASIO_INCLUDE_DIR})
target_compile_definitions(tele_asio INTERFACE ASIO_STANDALONE ASIO_NO_DEPRECATED)
target_link_libraries(tele_asio INTERFACE Threads::Threads)

add_subdirectory(core)
add_subdirectory(process)
add_subdirectory(threads)
add_subdirectory(net)
add_subdirectory(drivers)
add_subdirectory(arm)
add_subdirectory(video)
add_subdirectory(config)
add_subdirectory(sim)
add_subdirectory(engine)
if(TELE_BUILD_GUI)
  add_subdirectory(gui)
endif()
add_subdirectory(apps)
if(TELE_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(TELE_INSTALL)
  include(cmake/tele_install.cmake)
endif()

if(TELE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(examples)
  add_subdirectory(tests)
endif()
if(TELE_BUILD_PERF)
  add_subdirectory(perf)
endif()
