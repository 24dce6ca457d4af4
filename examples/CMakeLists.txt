add_executable(embed_engines embed_engines.cpp)
target_link_libraries(embed_engines PRIVATE tele::engine tele::sim tele_options)
add_test(NAME example_embed_engines COMMAND embed_engines)
set_tests_properties(example_embed_engines PROPERTIES LABELS "threaded;example" TIMEOUT 60)

# Both engines host-driven: the integrator's own 1 kHz loop ticks them (tele/engine/drive.hpp).
add_executable(host_loop host_loop.cpp)
target_link_libraries(host_loop PRIVATE tele::engine tele::sim tele_options)
add_test(NAME example_host_loop COMMAND host_loop)
set_tests_properties(example_host_loop PROPERTIES LABELS "threaded;example" TIMEOUT 60)
