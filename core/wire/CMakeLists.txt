# mugshot::wire - the compressed RGB-D frame and packed-cluster codecs, and
# the rule for a server address.
# Depends on no PCL, so the client library stays light.
add_library(mugshot_wire
  src/codec.cc
  src/image_codecs.cc
  src/address.cc
)
add_library(mugshot::wire ALIAS mugshot_wire)
target_include_directories(mugshot_wire PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/core/include>)
target_link_libraries(mugshot_wire
  PRIVATE PkgConfig::ZSTD PkgConfig::TURBOJPEG PkgConfig::PNG OpenSSL::Crypto)
target_compile_options(mugshot_wire PRIVATE -Wall -Wextra)
