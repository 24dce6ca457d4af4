add_library(tele_core STATIC
  src/histogram.cpp
  src/teleop_mapping.cpp
  src/force_mapping.cpp
  src/metrics_json.cpp
  src/motion_model.cpp)
add_library(tele::core ALIAS tele_core)
target_include_directories(tele_core PUBLIC include)
target_link_libraries(tele_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE tele_options)
