# mugshot::sim - the virtual RGB-D sensor (issue 4): meshes, a z-buffer
# renderer with a Kinect-like sensor model, random table-top scenes and
# dataset writing.
#
# It needs only the header-only types of mugshot::core (cloud.h, status.h), so
# it takes core's include folder rather than linking mugshot_core: the sim
# builds (and users can generate data) without the recognition pipeline.
add_library(mugshot_sim
  src/mesh.cc
  src/mesh_io.cc
  src/objects.cc
  src/render.cc
  src/scene.cc
  src/dataset.cc
)
add_library(mugshot::sim ALIAS mugshot_sim)
target_include_directories(mugshot_sim PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/core/include>)
# Only pcl_common (point types, in cloud.h) and pcl_io (PCD writing): the
# full mugshot::pcl set drags in FLANN's bare -lhdf5 link flag.
target_link_libraries(mugshot_sim
  PUBLIC pcl_common Eigen3::Eigen
  PRIVATE pcl_io nlohmann_json::nlohmann_json)
target_compile_options(mugshot_sim PRIVATE -Wall -Wextra)
