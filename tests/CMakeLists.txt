find_package(GTest REQUIRED)
include(GoogleTest)

# Shared test helpers: where the sensor data and the built binaries live.
add_library(mugshot_testing INTERFACE)
add_library(mugshot::testing ALIAS mugshot_testing)
target_include_directories(mugshot_testing INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(mugshot_testing INTERFACE
  MUGSHOT_DATA_DIR="${MUGSHOT_DATA_DIR}"
  MUGSHOT_BINARY_DIR="${CMAKE_BINARY_DIR}"
  MUGSHOT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(mugshot_testing INTERFACE GTest::gtest GTest::gtest_main)

# mugshot_add_test(NAME SOURCES... LIBS ...) - one gtest binary, its cases
# registered with CTest individually.
function(mugshot_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE mugshot::testing ${ARG_LIBS})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${ARG_TIMEOUT} LABELS "${ARG_LABELS}")
endfunction()

add_subdirectory(core)
add_subdirectory(wire)
add_subdirectory(db)
add_subdirectory(sim)
add_subdirectory(server)
add_subdirectory(integration)
add_subdirectory(deploy)

if(MUGSHOT_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# Fuzzing (tests/fuzz, docs/RELIABILITY.md): the libFuzzer targets need clang
# and MUGSHOT_BUILD_FUZZERS (deploy/fuzz.sh); every other build replays the
# saved crash inputs as ordinary CTest tests (label "fuzz").
option(MUGSHOT_BUILD_FUZZERS "Build the libFuzzer targets (clang only)" OFF)
option(MUGSHOT_FUZZ_REPLAY "Replay tests/fuzz regressions in normal builds" ON)
if(MUGSHOT_BUILD_FUZZERS OR MUGSHOT_FUZZ_REPLAY)
  add_subdirectory(fuzz)
endif()
