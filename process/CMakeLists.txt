# tele::process: the one way tele's programs run other programs (tele-demo its three sides, the
# tools their tele-demo sessions, the benchmarks, the tests the executables). It needs only
# tele::core, so that apps, tools and tests link it without the tools' tables and figures.
add_library(tele_process STATIC src/process.cpp)
add_library(tele::process ALIAS tele_process)
target_include_directories(tele_process PUBLIC include)
target_link_libraries(tele_process PUBLIC tele::core PRIVATE tele_options)
