# mugshot::core - segmentation, descriptors, metrics, kNN index and the
# meta-classifier. PCL is PUBLIC because cloud.h exposes pcl::PointCloud;
# FLANN is PRIVATE (index.h hides it behind a pimpl).
add_library(mugshot_core
  src/metrics.cc
  src/segmentation.cc
  src/descriptors.cc
  src/planar.cc
  src/scene_refine.cc
  src/index.cc
  src/classifier.cc
  src/pipeline.cc
)
add_library(mugshot::core ALIAS mugshot_core)
target_include_directories(mugshot_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(mugshot_core
  PUBLIC mugshot::pcl Eigen3::Eigen
  PRIVATE mugshot::flann nlohmann_json::nlohmann_json Threads::Threads)
target_compile_options(mugshot_core PRIVATE -Wall -Wextra)

add_subdirectory(wire)
add_subdirectory(sim)
