# cmake --install: the libraries from tele::engine down, their headers, and a package config, so
# that another project finds them with find_package(tele CONFIG) (examples/consumer/). The
# window (gui/), the apps and the tools are not part of the package.
include(CMakePackageConfigHelpers)

set(TELE_PACKAGE_TARGETS tele_core tele_threads tele_net tele_drivers tele_arm tele_video
                         tele_config tele_sim tele_engine)
foreach(t IN LISTS TELE_PACKAGE_TARGETS)
  string(REPLACE "tele_" "" name ${t})
  set_target_properties(${t} PROPERTIES EXPORT_NAME ${name})
  get_target_property(dir ${t} SOURCE_DIR)
  # cli.hpp is the apps' command line on CLI11 (tele::cli), not the package's.
  install(DIRECTORY ${dir}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
          PATTERN cli.hpp EXCLUDE)
endforeach()
set_target_properties(tele_asio PROPERTIES EXPORT_NAME asio)

install(TARGETS ${TELE_PACKAGE_TARGETS} tele_asio EXPORT teleTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(TELE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/tele)
install(EXPORT teleTargets NAMESPACE tele:: DESTINATION ${TELE_CMAKE_DIR})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/teleConfig.cmake.in
                              ${CMAKE_CURRENT_BINARY_DIR}/teleConfig.cmake
                              INSTALL_DESTINATION ${TELE_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/teleConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/teleConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/teleConfigVersion.cmake
        DESTINATION ${TELE_CMAKE_DIR})
