add_library(tele_engine STATIC
  src/master_engine.cpp
  src/master_metrics.cpp
  src/master_link.cpp
  src/haptic_force.cpp
  src/anchored_mapping.cpp
  src/slave_engine.cpp
  src/slave_link.cpp
  src/slave_control.cpp
  src/phase_aligner.cpp
  src/master_video.cpp
  src/slave_camera.cpp
  src/compositor.cpp
  src/camera_command.cpp
  src/command_gate.cpp
  src/vr_sync.cpp
  src/link_security.cpp
  src/safety_supervisor.cpp
  src/passivity.cpp
  src/local_model.cpp
  src/surface_estimator.cpp)
add_library(tele::engine ALIAS tele_engine)
target_include_directories(tele_engine PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tele_engine PUBLIC tele::config tele::drivers tele::arm tele::video tele::net tele::threads tele::core
                      PRIVATE $<BUILD_INTERFACE:tele_options>)
