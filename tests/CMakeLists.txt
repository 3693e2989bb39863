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

# mugshot_add_test(NAME SOURCES... LIBS ... [LABELS ...] [TSAN]
#                  [ASAN_EXCLUDE Suite.Case...])
# - one gtest binary, its cases registered with CTest individually.
# Sanitizer jobs select by label, so a new test joins them by default:
#   asan  every case, unless its target lists it in ASAN_EXCLUDE (the
#         ASan+UBSan job runs `ctest -L asan`, building
#         the target sanitize_asan_tests). Excluded are only cases that
#         assert wall-clock bounds (ASan runs 2-5x slower) or repeat, over
#         hundreds of views, what other cases of the binary run under ASan;
#   tsan  the binaries that say TSAN: those whose code runs on several
#         threads (the TSan job runs `ctest -L tsan`, target
#         sanitize_tsan_tests; TSan's 5-15x slowdown keeps it to them).
function(mugshot_add_test name)
  cmake_parse_arguments(ARG "TSAN" "TIMEOUT"
                        "SOURCES;LIBS;LABELS;ASAN_EXCLUDE" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE mugshot::testing ${ARG_LIBS})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  set(labels ${ARG_LABELS})
  if(ARG_TSAN)
    list(APPEND labels tsan)
    set_property(GLOBAL APPEND PROPERTY MUGSHOT_TSAN_TESTS ${name})
  endif()
  set(excluded_labels "${labels}")
  list(APPEND labels asan)
  set_property(GLOBAL APPEND PROPERTY MUGSHOT_ASAN_TESTS ${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  # Labels are set by a file CTest reads after the discovered cases: CMake
  # 3.25's discovery splits a list given in PROPERTIES, so that only the
  # first label would stick. CTest adds labels to those a case has, so each
  # case is labelled once, with or without asan.
  set(label_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
  file(WRITE ${label_file}
    "set(asan_excluded [==[${ARG_ASAN_EXCLUDE}]==])\n"
    "foreach(t IN LISTS ${name}_TESTS)\n"
    "  list(FIND asan_excluded \"\${t}\" at)\n"
    "  if(at LESS 0)\n"
    "    set_tests_properties(\"\${t}\" PROPERTIES LABELS \"${labels}\")\n"
    "  else()\n"
    "    set_tests_properties(\"\${t}\" PROPERTIES LABELS \"${excluded_labels}\")\n"
    "  endif()\n"
    "endforeach()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${label_file})
endfunction()

add_subdirectory(core)
add_subdirectory(wire)
add_subdirectory(db)
add_subdirectory(sim)
add_subdirectory(server)
add_subdirectory(integration)
add_subdirectory(deploy)

# What the sanitizer jobs build: every binary their label selects, and the
# programs the integration tests start.
foreach(kind asan tsan)
  string(TOUPPER ${kind} upper)
  get_property(tests GLOBAL PROPERTY MUGSHOT_${upper}_TESTS)
  add_custom_target(sanitize_${kind}_tests)
  add_dependencies(sanitize_${kind}_tests ${tests})
  if(kind STREQUAL asan)
    add_dependencies(sanitize_asan_tests mugshot)  # cli_test, access_test
  endif()
  if(TARGET mugshotd)
    add_dependencies(sanitize_${kind}_tests mugshotd)
  endif()
endforeach()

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
