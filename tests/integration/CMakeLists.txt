# Integration tests: real binaries talking over gRPC. Each block is owned by
# its implementer.

# --- server tests ---
# gRPC health-check stubs (Debian ships no health.proto): C++ for
# bad_input_test; python_client_test.py generates its own at run time.
set(MUGSHOT_HEALTH_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/health.proto)
set(MUGSHOT_HEALTH_GEN ${CMAKE_CURRENT_BINARY_DIR}/health_gen)
add_custom_command(
  OUTPUT ${MUGSHOT_HEALTH_GEN}/health.pb.cc ${MUGSHOT_HEALTH_GEN}/health.pb.h
         ${MUGSHOT_HEALTH_GEN}/health.grpc.pb.cc
         ${MUGSHOT_HEALTH_GEN}/health.grpc.pb.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${MUGSHOT_HEALTH_GEN}
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${MUGSHOT_HEALTH_GEN} --grpc_out=${MUGSHOT_HEALTH_GEN}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${MUGSHOT_HEALTH_PROTO}
  DEPENDS ${MUGSHOT_HEALTH_PROTO}
  COMMENT "Generating C++ from health.proto")
add_library(mugshot_health_proto STATIC
  ${MUGSHOT_HEALTH_GEN}/health.pb.cc ${MUGSHOT_HEALTH_GEN}/health.grpc.pb.cc)
target_include_directories(mugshot_health_proto SYSTEM PUBLIC ${MUGSHOT_HEALTH_GEN})
target_link_libraries(mugshot_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

mugshot_add_test(bad_input_test
  SOURCES bad_input_test.cc
  LIBS mugshot::proto mugshot_health_proto mugshot::wire mugshot::core
       mugshot::db PkgConfig::ZSTD gRPC::grpc++
  LABELS integration server
  TIMEOUT 300)
add_dependencies(bad_input_test mugshotd)
# Round two: reserved and invisible names, degenerate and noisy inputs
# against their deadlines.
mugshot_add_test(hostile_test
  SOURCES hostile_test.cc
  LIBS mugshot::proto mugshot_health_proto mugshot::wire mugshot::core
       mugshot::db gRPC::grpc++
  LABELS integration server
  TIMEOUT 300
  # Wall-clock bounds on the deadline's effect, which ASan's slowdown moves;
  # the shutdown cases time SIGTERM by a random-depth frame's cost, minutes
  # under ASan (every other integration test stops its server by SIGTERM).
  ASAN_EXCLUDE HostileTest.ALargeNoisyFrameStopsAtItsDeadline
               HostileTest.AnOrdinaryFrameIsAnsweredBesideTwoLargeHostileOnes
               HostileTest.DegenerateClustersAnswerWithinTheirDeadline
               ShutdownTest.SigtermLetsAnInFlightClassifyFinishAndExitsCleanly
               ShutdownTest.SigtermPastTheGracePeriodCancelsTheCallAndExitsCleanly)
add_dependencies(hostile_test mugshotd)
# Issue 17's cost property: degenerate and random inputs of growing size,
# each answered and its worker free within its deadline plus 1 s. Every case
# asserts wall-clock bounds, which ASan's slowdown moves, and each runs alone
# (RUN_SERIAL): a second test's server on the same cores would be measured
# as this one's cost.
mugshot_add_test(cost_bound_test
  SOURCES cost_bound_test.cc
  LIBS mugshot::proto mugshot_health_proto mugshot::wire Eigen3::Eigen
       gRPC::grpc++
  LABELS integration server
  TIMEOUT 300
  ASAN_EXCLUDE CostBoundTest.CoincidentClustersOfGrowingSize
               CostBoundTest.CollinearClustersOfGrowingSize
               CostBoundTest.RandomClustersOfGrowingSize
               CostBoundTest.RandomClustersUpToTheLargestAccepted
               CostBoundTest.RandomDepthFramesUpToTheLargestAccepted
               CostBoundBesideTest.AnOrdinaryFrameAnswersBesideTwoHostileOnes)
add_dependencies(cost_bound_test mugshotd)
set(_serial ${CMAKE_CURRENT_BINARY_DIR}/cost_bound_test_serial.cmake)
file(WRITE ${_serial}
  "foreach(t IN LISTS cost_bound_test_TESTS)\n"
  "  set_tests_properties(\"\${t}\" PROPERTIES RUN_SERIAL TRUE)\n"
  "endforeach()\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${_serial})

add_executable(mugshot_server_fixtures server_fixtures.cc)
# Not mugshot::testing: that brings gtest_main, and the fixtures have their own
# main. They only share the header-only helpers under support/.
target_include_directories(mugshot_server_fixtures PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/../support)
target_link_libraries(mugshot_server_fixtures PRIVATE mugshot::wire Eigen3::Eigen)

# Twice, in name order and reversed: no test may lean on another's leftovers.
foreach(order forward reverse)
  set(flag)
  if(order STREQUAL reverse)
    set(flag --reverse)
  endif()
  add_test(NAME python_client_${order}
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py
      --mugshotd $<TARGET_FILE:mugshotd>
      --fixtures $<TARGET_FILE:mugshot_server_fixtures>
      --proto-dir ${CMAKE_SOURCE_DIR}/proto
      --health-proto ${MUGSHOT_HEALTH_PROTO} ${flag})
  set_tests_properties(python_client_${order} PROPERTIES TIMEOUT 300
    LABELS "integration;server")
endforeach()
# --- end server tests ---

# --- client tests ---
# The client library and CLI against a real mugshotd (spawned per test).
mugshot_add_test(client_test
  SOURCES client_test.cc
  LIBS mugshot::client_pcl pcl_io mugshot::wire mugshot::db
  LABELS integration)
# health_codec.h is private to the library; the test checks it directly.
target_include_directories(client_test PRIVATE ${CMAKE_SOURCE_DIR}/client/src)
mugshot_add_test(cli_test
  SOURCES cli_test.cc
  LIBS mugshot::wire nlohmann_json::nlohmann_json
  LABELS integration
  # 700 kitchen views uploaded and then interrupted (2 min under ASan); the
  # other bulk-upload cases run the same code under it.
  ASAN_EXCLUDE CliTest.AnInterruptedBulkUploadCommitsWhatWasSentAndSaysSo)
foreach(t client_test cli_test)
  if(TARGET mugshotd)
    add_dependencies(${t} mugshotd)
  endif()
  add_dependencies(${t} mugshot)
endforeach()

# --- eval tests ---
# The evaluation bars of issue 4 on a small synthetic set, through the real
# server and CLI (mugshot synth + mugshot eval --check ...).
foreach(scenario paper multi unknown far wrgbd mosd)
  add_test(NAME eval_small_${scenario}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_small.sh
      $<TARGET_FILE:mugshotd> $<TARGET_FILE:mugshot> ${scenario})
  set_tests_properties(eval_small_${scenario} PROPERTIES
    TIMEOUT 900 LABELS "integration;eval" SKIP_RETURN_CODE 77
    ENVIRONMENT "MUGSHOT_DATA_DIR=${MUGSHOT_DATA_DIR}")
endforeach()

# --- reliability tests (issue 6: crash safety, concurrency, overload) ---
# Each spawns the build tree's mugshotd; concurrency_test is the TSan job's
# (.ci/run), crash_test and overload_test also run under ASan.
foreach(t crash_test concurrency_test overload_test)
  # crash and concurrency tests run under TSan too (their mugshotd is the
  # TSan build's).
  set(tsan)
  if(NOT t STREQUAL overload_test)
    set(tsan TSAN)
  endif()
  mugshot_add_test(${t}
    SOURCES ${t}.cc
    LIBS mugshot::client mugshot::core mugshot::wire PkgConfig::SQLITE3
         Eigen3::Eigen
    LABELS integration reliability
    TIMEOUT 600
    ${tsan})
  add_dependencies(${t} mugshotd)
endforeach()
# --- end reliability tests ---

# --- access tests (issue 6: TLS, mutual TLS, bearer tokens) ---
# Certificates are made at run time with the openssl CLI.
mugshot_add_test(access_test
  SOURCES access_test.cc
  LIBS mugshot::client mugshot::wire
  LABELS integration
  TIMEOUT 300)
add_dependencies(access_test mugshotd mugshot)
# --- end access tests ---

# --- replication tests (issue 7: read replicas over WatchViews) ---
mugshot_add_test(replication_test
  SOURCES replication_test.cc
  LIBS mugshot::client mugshot::wire mugshot::proto gRPC::grpc++
  LABELS integration
  TIMEOUT 300)
add_dependencies(replication_test mugshotd)
# --- end replication tests ---
