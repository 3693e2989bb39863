# Fuzzing of every parser that sees untrusted bytes (docs/RELIABILITY.md,
# "Fuzzing"). One source per fuzzer, built two ways:
#
#  * MUGSHOT_BUILD_FUZZERS=ON (clang, see deploy/fuzz.sh): libFuzzer binaries
#    fuzz_<name>, with ASan+UBSan, plus make_corpus, which writes the seed
#    corpus from the real frames into the build folder. The libraries under
#    test (mugshot::wire, mugshot::proto, mugshot::core) get coverage
#    instrumentation too, in this build folder only.
#  * otherwise (the normal build): fuzz_<name>_replay = the same entry point
#    + replay_main.cc, and a CTest test that replays regressions/<name>/ (the
#    inputs that once crashed) and the committed seeds in corpus/<name>/.

set(MUGSHOT_FUZZ_SANITIZERS address,undefined)
set(MUGSHOT_FUZZ_COMPILE_FLAGS
  -fsanitize=fuzzer-no-link,${MUGSHOT_FUZZ_SANITIZERS}
  -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)

if(MUGSHOT_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MUGSHOT_BUILD_FUZZERS needs clang (libFuzzer); "
                        "configure with -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  # Coverage feedback and sanitizer checks inside the code under test.
  foreach(_t mugshot_wire mugshot_proto mugshot_core)
    target_compile_options(${_t} PRIVATE ${MUGSHOT_FUZZ_COMPILE_FLAGS})
  endforeach()
endif()

# mugshot_fuzz_target(NAME SOURCES ... LIBS ... [INCLUDES ...] [DEFINES ...])
function(mugshot_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;INCLUDES;DEFINES" ${ARGN})
  if(MUGSHOT_BUILD_FUZZERS)
    set(_exe ${name})
    add_executable(${_exe} ${ARG_SOURCES})
    target_compile_options(${_exe} PRIVATE
      -fsanitize=fuzzer,${MUGSHOT_FUZZ_SANITIZERS}
      -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
    target_link_options(${_exe} PRIVATE
      -fsanitize=fuzzer,${MUGSHOT_FUZZ_SANITIZERS})
  else()
    set(_exe ${name}_replay)
    add_executable(${_exe} ${ARG_SOURCES} replay_main.cc)
    add_test(NAME ${name}_regressions
      COMMAND ${_exe} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name}
                      ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(${name}_regressions PROPERTIES
      LABELS fuzz TIMEOUT 120)
  endif()
  target_include_directories(${_exe} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
                                             ${ARG_INCLUDES})
  target_compile_definitions(${_exe} PRIVATE ${ARG_DEFINES})
  target_link_libraries(${_exe} PRIVATE ${ARG_LIBS})
  target_compile_options(${_exe} PRIVATE -Wall -Wextra)
endfunction()

mugshot_fuzz_target(fuzz_wire_depth SOURCES fuzz_wire_depth.cc
  LIBS mugshot::wire)
mugshot_fuzz_target(fuzz_wire_color SOURCES fuzz_wire_color.cc
  LIBS mugshot::wire)
mugshot_fuzz_target(fuzz_wire_cluster SOURCES fuzz_wire_cluster.cc
  LIBS mugshot::wire)

# The server's conversion and text rules are compiled in directly: they need
# PCL's point types and headers only, not mugshot::core, whose PCL
# segmentation the fuzzer's instrumented build would have to link.
mugshot_fuzz_target(fuzz_server_request
  SOURCES fuzz_server_request.cc ${CMAKE_SOURCE_DIR}/server/convert.cc
    ${CMAKE_SOURCE_DIR}/server/text.cc
  INCLUDES ${CMAKE_SOURCE_DIR}/server ${CMAKE_SOURCE_DIR}/core/include
  LIBS mugshot::proto mugshot::wire spdlog::spdlog Eigen3::Eigen pcl_common)

# The CLI's loader, likewise compiled in from client/cli (the CLI is an
# executable too).
set(_cli ${CMAKE_SOURCE_DIR}/client/cli)
foreach(_ext pcd ply)
  mugshot_fuzz_target(fuzz_cli_${_ext}
    SOURCES fuzz_cli_cloud.cc ${_cli}/input.cc ${_cli}/crop_input.cc
            ${_cli}/image_io.cc
    INCLUDES ${_cli} ${CMAKE_SOURCE_DIR}/client/include
    DEFINES MUGSHOT_FUZZ_EXT="${_ext}"
    LIBS mugshot::wire pcl_io pcl_segmentation pcl_sample_consensus pcl_common PkgConfig::PNG PkgConfig::TIFF
         PkgConfig::TURBOJPEG)
endforeach()

# The core's PCL stages on clouds made to be degenerate (coincident,
# collinear, one voxel's worth of points, NaN and Inf): their cost, not
# their parsing, is under test, so the input is a recipe, not a cloud.
mugshot_fuzz_target(fuzz_core_degenerate
  SOURCES fuzz_core_degenerate.cc
  LIBS mugshot::core)

if(MUGSHOT_BUILD_FUZZERS)
  # Seed corpus generator (run by deploy/fuzz.sh); links the instrumented
  # wire library, hence the sanitizer runtimes.
  add_executable(fuzz_make_corpus make_corpus.cc)
  target_link_libraries(fuzz_make_corpus PRIVATE
    mugshot::wire mugshot::proto pcl_io pcl_common)
  target_compile_options(fuzz_make_corpus PRIVATE
    -fsanitize=${MUGSHOT_FUZZ_SANITIZERS})
  target_link_options(fuzz_make_corpus PRIVATE
    -fsanitize=${MUGSHOT_FUZZ_SANITIZERS})
endif()
