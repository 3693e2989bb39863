# mugshotd - the gRPC recognition server.
add_executable(mugshotd
  main.cc
  service.cc
  convert.cc
  startup.cc
  thread_pool.cc
  replication.cc
  follower.cc
  access.cc
  auth.cc
  tls.cc
)
target_include_directories(mugshotd PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(mugshotd PRIVATE
  MUGSHOT_VERSION="${PROJECT_VERSION}")
target_link_libraries(mugshotd PRIVATE
  mugshot::proto mugshot::core mugshot::wire mugshot::db
  spdlog::spdlog CLI11::CLI11
  gRPC::grpc++ gRPC::grpc++_reflection
  OpenSSL::Crypto
  Threads::Threads)
target_compile_options(mugshotd PRIVATE -Wall -Wextra)
install(TARGETS mugshotd RUNTIME DESTINATION bin)
