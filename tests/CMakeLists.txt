# One doctest executable per module, mirroring the source tree; all run through ctest.
find_package(doctest REQUIRED)

add_library(tele_doctest_main OBJECT support/doctest_main.cpp)
target_link_libraries(tele_doctest_main PUBLIC doctest::doctest)

# tele_add_test(NAME SOURCES... LIBS libs... [LABELS labels...])
function(tele_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES} $<TARGET_OBJECTS:tele_doctest_main>)
  target_link_libraries(${name} PRIVATE ${T_LIBS} doctest::doctest tele_options)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  add_test(NAME ${name} COMMAND ${name})
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()

tele_add_test(test_core
  SOURCES core/test_histogram.cpp core/test_teleop_mapping.cpp core/test_force_mapping.cpp
  LIBS tele::core)
tele_add_test(test_threads
  SOURCES threads/test_spsc_ring.cpp threads/test_mailbox.cpp threads/test_periodic_thread.cpp
          threads/test_rt_log.cpp
  LIBS tele::threads LABELS threaded)
tele_add_test(test_drivers
  SOURCES drivers/test_kinematics.cpp drivers/test_sim_arm.cpp drivers/test_sim_fts.cpp
          drivers/test_scripted_operator.cpp
  LIBS tele::drivers)
