# Thin executables over the engines.
foreach(app tele_slave tele_master tele_link)
  string(REPLACE "_" "-" exe ${app})
  add_executable(${exe} ${app}.cpp)
  target_link_libraries(${exe} PRIVATE tele::engine tele_options)
endforeach()
add_executable(tele-demo tele_demo.cpp child_process.cpp)
target_link_libraries(tele-demo PRIVATE tele::config tele_options)
