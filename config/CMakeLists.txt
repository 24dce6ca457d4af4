# Profiles are compiled in, so the binaries run with no file around; the .toml files in
# profiles/ stay the source of truth (an added, removed or edited profile re-runs CMake).
file(GLOB TELE_PROFILE_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/profiles/*.toml)
set(TELE_EMBEDDED "")
foreach(f IN LISTS TELE_PROFILE_FILES)
  get_filename_component(name ${f} NAME_WE)
  file(READ ${f} text)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${f})
  string(APPEND TELE_EMBEDDED "    {\"${name}\", R\"tele_profile(${text})tele_profile\"},\n")
endforeach()
configure_file(src/embedded_profiles.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_profiles.cpp @ONLY)

add_library(tele_config STATIC src/profile.cpp src/motion_model_file.cpp
                               ${CMAKE_CURRENT_BINARY_DIR}/embedded_profiles.cpp)
add_library(tele::config ALIAS tele_config)
target_include_directories(tele_config PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}> PRIVATE ${TOMLPP_INCLUDE_DIR})
target_link_libraries(tele_config PUBLIC tele::core tele::net tele::threads
                      PRIVATE $<BUILD_INTERFACE:tele_options>)

# The executables' common command line (tele/config/cli.hpp: --profile, --set, --version, ...) on
# CLI11: for tele's apps and tools, not part of the installed package, so that an embedder does
# not inherit CLI11.
add_library(tele_cli STATIC src/cli.cpp)
add_library(tele::cli ALIAS tele_cli)
target_link_libraries(tele_cli PUBLIC tele::config CLI11::CLI11 PRIVATE tele_options)
