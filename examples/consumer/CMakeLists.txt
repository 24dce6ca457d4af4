# A project of an integrator's that uses tele, in either of the two ways a CMake project can:
#   installed:       cmake --install <tele-build> --prefix P
#                    cmake -S examples/consumer -B B -DCMAKE_PREFIX_PATH=P
#   as a subproject: cmake -S examples/consumer -B B -DTELE_SOURCE_DIR=<tele source tree>
# It builds the embedding example (../embed_engines.cpp: both engines in one process, the
# integrator's own haptic driver, the simulated arm) against tele::engine and tele::sim. scripts/check-package.sh, run by CI,
# does both and runs the result.
cmake_minimum_required(VERSION 3.25)
project(tele_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

set(TELE_SOURCE_DIR "" CACHE PATH "tele's source tree, to build it as a subproject")
if(TELE_SOURCE_DIR)
  # Only what the consumer links is built: no apps, tests, tools or window.
  set(TELE_BUILD_GUI OFF)
  add_subdirectory(${TELE_SOURCE_DIR} tele EXCLUDE_FROM_ALL)
else()
  find_package(tele 0.1 CONFIG REQUIRED)
endif()

add_executable(embed_engines ${CMAKE_CURRENT_SOURCE_DIR}/../embed_engines.cpp)
target_link_libraries(embed_engines PRIVATE tele::engine tele::sim)
