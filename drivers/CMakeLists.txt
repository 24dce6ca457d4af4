add_library(tele_drivers STATIC
  src/kinematics.cpp
  src/work_cell.cpp
  src/sim_arm.cpp
  src/sim_fts.cpp
  src/scripted_operator.cpp
  src/sim_camera.cpp)
add_library(tele::drivers ALIAS tele_drivers)
target_include_directories(tele_drivers PUBLIC include)
target_link_libraries(tele_drivers PUBLIC tele::core PRIVATE tele_options)
