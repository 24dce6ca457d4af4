add_executable(embed_engines embed_engines.cpp)
target_link_libraries(embed_engines PRIVATE tele::engine tele_options)
add_test(NAME example_embed_engines COMMAND embed_engines)
set_tests_properties(example_embed_engines PROPERTIES LABELS "threaded;example" TIMEOUT 60)
