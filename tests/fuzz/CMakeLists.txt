# Fuzz targets (docs/fuzzing.md). Each target is one source file, <name>.cpp, that defines
# LLVMFuzzerTestOneInput, with its seed corpus in corpus/<name>/ and the crashing inputs found so
# far in regressions/<name>/. Every build makes fuzz_replay_<name>, the target under a plain main
# (replay_main.cpp), and a ctest that replays the corpus and the regressions through it, so the
# sanitizer builds run them too. With TELE_FUZZ=ON (clang) it also makes <name>_fuzzer, the
# libFuzzer executable, which scripts/fuzz.sh runs.

add_library(tele_fuzz_replay_main OBJECT replay_main.cpp)
target_link_libraries(tele_fuzz_replay_main PRIVATE tele_options)
if(TELE_FUZZ)
  add_custom_target(tele_fuzzers)
endif()

# tele_add_fuzz_target(NAME LIBS libs...): adding a target is one call of this.
function(tele_add_fuzz_target name)
  cmake_parse_arguments(F "" "" "LIBS" ${ARGN})
  add_executable(fuzz_replay_${name} ${name}.cpp $<TARGET_OBJECTS:tele_fuzz_replay_main>)
  target_link_libraries(fuzz_replay_${name} PRIVATE ${F_LIBS} tele_options)
  add_test(NAME fuzz_replay_${name}
           COMMAND fuzz_replay_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
                   ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  set_tests_properties(fuzz_replay_${name} PROPERTIES LABELS fuzz)
  if(TELE_FUZZ)
    add_executable(${name}_fuzzer ${name}.cpp)
    target_link_libraries(${name}_fuzzer PRIVATE ${F_LIBS} tele_options)
    target_compile_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
    target_link_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
    add_dependencies(tele_fuzzers ${name}_fuzzer)
  endif()
endfunction()

tele_add_fuzz_target(wire_decode LIBS tele::net)
tele_add_fuzz_target(frame_reassembly LIBS tele::net)
tele_add_fuzz_target(profile LIBS tele::config)
# The secure session target drives libsodium's random numbers itself (deterministic runs).
find_package(PkgConfig REQUIRED)
pkg_check_modules(TELE_FUZZ_SODIUM REQUIRED IMPORTED_TARGET libsodium)
tele_add_fuzz_target(secure_session LIBS tele::net PkgConfig::TELE_FUZZ_SODIUM)

# The seed corpora and dictionaries are what tele_fuzz_seeds makes from the real encoder,
# fragmenter and profiles; the test fails, naming the command to run, when they are stale.
add_executable(tele_fuzz_seeds make_seeds.cpp)
target_link_libraries(tele_fuzz_seeds PRIVATE tele::config tele::net tele_options)
add_test(NAME fuzz_seeds_current COMMAND tele_fuzz_seeds --check ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(fuzz_seeds_current PROPERTIES LABELS fuzz)
