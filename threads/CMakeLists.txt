add_library(tele_threads STATIC
  src/realtime.cpp
  src/periodic_thread.cpp
  src/rt_log.cpp
  src/signals.cpp)
add_library(tele::threads ALIAS tele_threads)
target_include_directories(tele_threads PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tele_threads PUBLIC tele::core spdlog::spdlog Threads::Threads PRIVATE $<BUILD_INTERFACE:tele_options>)
