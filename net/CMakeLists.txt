add_library(tele_net STATIC
  src/wire.cpp
  src/udp_channel.cpp
  src/clock_sync.cpp
  src/link_emulator.cpp
  src/video_fragmenter.cpp
  src/frame_reassembly.cpp
  src/secure_session.cpp
  src/sim_network.cpp)
add_library(tele::net ALIAS tele_net)
target_include_directories(tele_net PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
target_link_libraries(tele_net PUBLIC tele::core tele_asio nlohmann_json::nlohmann_json
                      PRIVATE PkgConfig::SODIUM $<BUILD_INTERFACE:tele_options>)
