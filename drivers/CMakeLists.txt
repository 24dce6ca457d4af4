# The device contract: the interfaces the engines drive (HapticDevice, RobotArm,
# ForceTorqueSensor, Camera, OperatorView), and the adapters and real devices behind them
# (MirroredArm publishes an arm's state to other threads; PointerStylus is the window's mouse).
# The simulators are in sim/, the arm model in arm/.
add_library(tele_drivers STATIC
  src/pointer_stylus.cpp
  src/arm_mirror.cpp)
add_library(tele::drivers ALIAS tele_drivers)
target_include_directories(tele_drivers PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tele_drivers PUBLIC tele::core tele::threads PRIVATE $<BUILD_INTERFACE:tele_options>)
