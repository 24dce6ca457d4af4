add_library(tele_drivers STATIC
  src/kinematics.cpp
  src/work_cell.cpp
  src/motion_planner.cpp
  src/sim_arm.cpp
  src/sim_fts.cpp
  src/scripted_operator.cpp
  src/pointer_stylus.cpp
  src/sim_camera.cpp
  src/arm_mirror.cpp)
add_library(tele::drivers ALIAS tele_drivers)
target_include_directories(tele_drivers PUBLIC include)
target_link_libraries(tele_drivers PUBLIC tele::core tele::threads PRIVATE tele_options)
