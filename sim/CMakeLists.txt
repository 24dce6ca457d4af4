# The simulated devices behind the drivers/ interfaces, as the embedded default runs them: the
# arm, the force-torque sensor (contact from the work cell's geometry), the pan/tilt/zoom camera,
# the scripted operator, and SimSlaveDevices/SimMasterDevices that build them from a profile.
add_library(tele_sim STATIC
  src/sim_arm.cpp
  src/sim_fts.cpp
  src/scripted_operator.cpp
  src/sim_camera.cpp
  src/sim_setup.cpp)
add_library(tele::sim ALIAS tele_sim)
target_include_directories(tele_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tele_sim PUBLIC tele::drivers tele::arm tele::config
                      PRIVATE $<BUILD_INTERFACE:tele_options>)
