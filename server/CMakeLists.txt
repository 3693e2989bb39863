# mugshotd - the gRPC recognition server: the service as a library that
# main.cc and the tests link.
add_library(mugshot_server STATIC
  service.cc
  add_views.cc
  call_util.cc
  convert.cc
  text.cc
  startup.cc
  thread_pool.cc
  health_watch.cc
  replication.cc
  follower.cc
  access.cc
  auth.cc
  tls.cc
)
add_library(mugshot::server ALIAS mugshot_server)
# The headers sit beside their sources; they expose the proto, core, wire and
# db types, gRPC's server API and (access.h) CLI11's App.
target_include_directories(mugshot_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mugshot_server
  PUBLIC mugshot::proto mugshot::core mugshot::wire mugshot::db
    gRPC::grpc++ CLI11::CLI11
  PRIVATE spdlog::spdlog OpenSSL::Crypto Threads::Threads)
target_compile_options(mugshot_server PRIVATE -Wall -Wextra)

add_executable(mugshotd main.cc)
target_compile_definitions(mugshotd PRIVATE
  MUGSHOT_VERSION="${PROJECT_VERSION}")
target_link_libraries(mugshotd PRIVATE
  mugshot::server spdlog::spdlog CLI11::CLI11 gRPC::grpc++_reflection
  Threads::Threads)
target_compile_options(mugshotd PRIVATE -Wall -Wextra)
install(TARGETS mugshotd RUNTIME DESTINATION bin)
