add_library(tele_engine STATIC
  src/master_engine.cpp
  src/slave_engine.cpp
  src/phase_aligner.cpp
  src/sim_setup.cpp
  src/master_video.cpp
  src/slave_camera.cpp
  src/compositor.cpp
  src/camera_command.cpp
  src/command_gate.cpp
  src/vr_sync.cpp
  src/link_security.cpp)
add_library(tele::engine ALIAS tele_engine)
target_include_directories(tele_engine PUBLIC include)
target_link_libraries(tele_engine PUBLIC tele::config tele::drivers tele::video tele::net tele::threads tele::core
                      PRIVATE tele_options)
