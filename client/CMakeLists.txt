# mugshot::client - the C++ client library. Robot software links it, so its
# link interface carries only gRPC and the PCL-free wire codec: the generated
# proto is PRIVATE (pimpl in client.cc), and PCL appears only in the optional
# header-only pcl_adapter.h (link mugshot::client_pcl to use it).
add_library(mugshot_client
  src/client.cc
)
add_library(mugshot::client ALIAS mugshot_client)
target_include_directories(mugshot_client PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(mugshot_client
  PUBLIC mugshot::wire gRPC::grpc++
  PRIVATE mugshot::proto)
target_compile_options(mugshot_client PRIVATE -Wall -Wextra)

# The optional PCL adapter: header-only, adds PCL to whoever opts in.
add_library(mugshot_client_pcl INTERFACE)
add_library(mugshot::client_pcl ALIAS mugshot_client_pcl)
# pcl_common only: the adapter needs point types, and the full PCL set drags
# in FLANN's hdf5 link flags.
target_link_libraries(mugshot_client_pcl INTERFACE mugshot::client pcl_common)

add_subdirectory(cli)
