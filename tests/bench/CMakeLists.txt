# Benchmarks (Google Benchmark) and the gRPC load generator. Every benchmark
# runs next to its baseline in the same process; see docs/PERFORMANCE.md and
# run_all.sh. CTest runs everything once on tiny inputs (label "bench"),
# checking that it builds and runs, never timings.
find_package(benchmark REQUIRED)

function(mugshot_add_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    MUGSHOT_DATA_DIR="${MUGSHOT_DATA_DIR}")
  target_link_libraries(${name} PRIVATE benchmark::benchmark ${ARG_LIBS})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
endfunction()

mugshot_add_bench(knn_bench SOURCES knn_bench.cc
  LIBS mugshot::core mugshot::pcl mugshot::flann)
mugshot_add_bench(wire_bench SOURCES wire_bench.cc
  LIBS mugshot::wire mugshot::pcl)
mugshot_add_bench(scene_bench SOURCES scene_bench.cc
  LIBS mugshot::core mugshot::pcl mugshot::flann)

# The load generator: our own C++ client against a running or spawned
# mugshotd. It links core + db only to prepare the cold-start database.
add_executable(loadgen loadgen.cc)
target_include_directories(loadgen PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(loadgen PRIVATE
  MUGSHOT_DATA_DIR="${MUGSHOT_DATA_DIR}")
target_link_libraries(loadgen PRIVATE
  mugshot::client mugshot::client_pcl mugshot::core mugshot::db mugshot::pcl
  PkgConfig::SQLITE3 CLI11::CLI11 Threads::Threads)
target_compile_options(loadgen PRIVATE -Wall -Wextra)

set(MUGSHOT_BENCH_TARGETS knn_bench wire_bench scene_bench loadgen)
add_custom_target(benchmarks DEPENDS ${MUGSHOT_BENCH_TARGETS})

add_test(NAME bench_smoke
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_all.sh ${CMAKE_BINARY_DIR} --tiny
          --out ${CMAKE_CURRENT_BINARY_DIR}/smoke)
set_tests_properties(bench_smoke PROPERTIES LABELS "bench" TIMEOUT 900
  ENVIRONMENT "MUGSHOT_DATA_DIR=${MUGSHOT_DATA_DIR}")
