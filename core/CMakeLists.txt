add_library(tele_core STATIC
  src/histogram.cpp
  src/teleop_mapping.cpp
  src/force_mapping.cpp
  src/metrics_json.cpp
  src/motion_model.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/version_info.cpp)
add_library(tele::core ALIAS tele_core)
# tele::versionString() and gitRevision(), regenerated at every build (rewritten only on change).
add_custom_target(tele_version_info
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DVERSION=${PROJECT_VERSION}
          -DOUT=${CMAKE_CURRENT_BINARY_DIR}/version_info.cpp
          -P ${PROJECT_SOURCE_DIR}/cmake/tele_version.cmake
  BYPRODUCTS ${CMAKE_CURRENT_BINARY_DIR}/version_info.cpp
  COMMENT "tele version and git revision")
add_dependencies(tele_core tele_version_info)
target_include_directories(tele_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tele_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json PRIVATE $<BUILD_INTERFACE:tele_options>)
